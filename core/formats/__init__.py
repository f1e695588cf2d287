"""DroneShield file formats: the one way in (and out) for every file.

=====================  =======================================  ==========================
file                   reader (-> validated objects)            writer
=====================  =======================================  ==========================
``site.json``          :func:`read_site` -> :class:`Site`        :func:`write_site`
``detections.jsonl``   :func:`read_detections`, iter_detections  :func:`write_detections`
``truth.jsonl``        :func:`read_truth`, :func:`iter_truth`    :func:`write_truth`
``tracks.jsonl``       :func:`read_tracks`, :func:`iter_tracks`  :func:`write_tracks`
``assessments.jsonl``  :func:`read_assessments`                  :func:`write_assessments`
=====================  =======================================  ==========================

Every path argument accepts ``"-"`` (stdin for readers, stdout for writers),
a path, or an open text stream. JSON Lines readers return a
:class:`ReadResult` (valid ``records`` in file order plus every
:class:`FormatIssue`); ``read_site`` raises :class:`FormatError` listing
every issue. Frames and units of every field: ``docs/formats.md``.
"""
from .assessments import (
    ALERT_LEVELS,
    EVIDENCE_KEYS,
    assessment_from_dict,
    assessment_to_dict,
    iter_assessments,
    read_assessments,
    write_assessments,
)
from .common import (
    BinaryFileError,
    FormatError,
    FormatIssue,
    ReadResult,
    load_schema,
    schema_validator,
)
from .detections import (
    detection_from_dict,
    detection_to_dict,
    iter_detections,
    read_detections,
    write_detections,
)
from .site import (
    asset_to_dict,
    read_site,
    read_site_result,
    sensor_to_dict,
    site_from_dict,
    site_to_dict,
    write_site,
)
from .tracks import (
    iter_tracks,
    read_tracks,
    track_from_dict,
    track_to_dict,
    write_tracks,
)
from .truth import iter_truth, read_truth, truth_from_dict, truth_to_dict, write_truth

FORMATS = ("site", "detections", "truth", "tracks", "assessments")

__all__ = [
    "ALERT_LEVELS",
    "EVIDENCE_KEYS",
    "FORMATS",
    "BinaryFileError",
    "FormatError",
    "FormatIssue",
    "ReadResult",
    "assessment_from_dict",
    "assessment_to_dict",
    "asset_to_dict",
    "detection_from_dict",
    "detection_to_dict",
    "iter_assessments",
    "iter_detections",
    "iter_tracks",
    "iter_truth",
    "load_schema",
    "read_assessments",
    "read_detections",
    "read_site",
    "read_site_result",
    "read_tracks",
    "read_truth",
    "schema_validator",
    "sensor_to_dict",
    "site_from_dict",
    "site_to_dict",
    "track_from_dict",
    "track_to_dict",
    "truth_from_dict",
    "truth_to_dict",
    "write_assessments",
    "write_detections",
    "write_site",
    "write_tracks",
    "write_truth",
]

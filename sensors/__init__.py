"""Sensor front-ends: adapters from real sensor outputs to DroneShield detections.

Each adapter turns one vendor or community format into
:class:`droneshield.core.types.Detection` records (validated the same way
as ``detections.jsonl``), so the tracker never sees a vendor format:

* :mod:`.adsb` — ADS-B receivers: SBS-1 / BaseStation messages (dump1090 port
  30003) and dump1090/readsb ``aircraft.json`` snapshots.
* :mod:`.yolo` — camera object detectors: YOLO-style normalised boxes
  ``(class, x_centre, y_centre, width, height)`` to pixel bboxes.

This layer imports only :mod:`droneshield.core`.
"""
from .adsb import AdsbDecodeError, aircraft_json_to_detections, sbs_to_detections
from .yolo import yolo_boxes_to_detections

__all__ = ["AdsbDecodeError", "sbs_to_detections", "aircraft_json_to_detections", "yolo_boxes_to_detections"]

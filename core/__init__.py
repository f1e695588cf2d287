"""DroneShield core: the vocabulary every layer stands on.

Frames and angles (:mod:`.angles`, :mod:`.frames`), the camera model
(:mod:`.camera`), frozen value types (:mod:`.types`), file formats and their
validation (:mod:`.formats`) and configuration (:mod:`.config`).

Conventions (used everywhere in the library):

* Local ENU metres around a site origin: x east, y north, z up.
* Azimuth: compass bearing, degrees clockwise from north, in [0, 360).
* Elevation: degrees above the horizontal plane, in [-90, 90].
* Time ``t`` in seconds (float), one time base per run.

``core`` imports no other DroneShield layer.
"""

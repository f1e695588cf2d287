"""Camera detector adapter: YOLO-style normalised boxes to pixel bbox detections.

YOLO detectors (and their label files) give ``class x_centre y_centre width
height`` normalised by the image size, origin top-left, plus a confidence.
DroneShield's camera detections carry ``bbox = [u_min, v_min, u_max, v_max]``
in pixels, origin top-left (see ``docs/formats.md``).
"""
from __future__ import annotations

import math
from typing import Iterable, List, Optional, Sequence, Tuple

from droneshield.core.types import Detection, Sensor

__all__ = ["yolo_boxes_to_detections"]


def yolo_boxes_to_detections(
    boxes: Iterable[Sequence[float]],
    sensor: Sensor,
    t_s: float,
    class_names: Optional[Sequence[str]] = None,
    first_id: int = 0,
) -> Tuple[List[Detection], List[str]]:
    """Convert ``(class_index, xc, yc, w, h, confidence)`` rows (normalised 0..1) to detections.

    Pixel size comes from ``sensor.intrinsics`` (width, height). Rows with
    values outside [0, 1], non-finite numbers or a box outside the image are
    returned as error strings naming the row and field, not dropped silently.
    """
    if sensor.type != "camera" or sensor.intrinsics is None:
        raise ValueError(f"sensor {sensor.id!r} is not a camera with intrinsics")
    W, H = float(sensor.intrinsics.width), float(sensor.intrinsics.height)
    dets: List[Detection] = []
    errors: List[str] = []
    for i, row in enumerate(boxes):
        if len(row) != 6:
            errors.append(f"row {i}: expected 6 values (class, xc, yc, w, h, confidence), got {len(row)}")
            continue
        cls_idx, xc, yc, w, h, conf = row
        names = ("xc", "yc", "w", "h", "confidence")
        bad = [n for n, v in zip(names, (xc, yc, w, h, conf)) if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v <= 1.0)]
        if bad:
            errors.append(f"row {i}: {bad[0]}: expected a number in [0, 1]")
            continue
        u0, u1 = (xc - w / 2) * W, (xc + w / 2) * W
        v0, v1 = (yc - h / 2) * H, (yc + h / 2) * H
        if u0 < -0.5 or v0 < -0.5 or u1 > W + 0.5 or v1 > H + 0.5:
            errors.append(f"row {i}: bbox: box extends outside the {int(W)}x{int(H)} image")
            continue
        name = None
        if class_names is not None:
            k = int(cls_idx)
            if not 0 <= k < len(class_names):
                errors.append(f"row {i}: class: index {k} not in 0..{len(class_names) - 1}")
                continue
            name = class_names[k]
        dets.append(Detection(t=float(t_s), sensor=sensor.id, id=first_id + len(dets), confidence=float(conf),
                              bbox=(max(u0, 0.0), max(v0, 0.0), min(u1, W), min(v1, H)), cls=name))
    return dets, errors

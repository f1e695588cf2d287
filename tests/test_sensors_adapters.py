"""Real sensor front-ends turn vendor formats into valid DroneShield detections."""
import json

import numpy as np
import pytest

from droneshield.core import formats
from droneshield.core.camera import Intrinsics
from droneshield.core.frames import GeodeticOrigin, geodetic_to_enu
from droneshield.core.types import Orientation, Sensor, Site
from droneshield.sensors import aircraft_json_to_detections, sbs_to_detections, yolo_boxes_to_detections

ADSB = Sensor(id="adsb1", type="adsb", position=(0.0, 0.0, 0.0), sigma_pos_m=5.0)
SITE = Site(sensors=(ADSB,), origin=(-1.9441, 30.0619, 1567.0))

SBS = """\
MSG,1,1,1,06A0B1,1,2026/12/12,10:00:00.000,2026/12/12,10:00:00.010,RWD451,,,,,,,,,,,0
MSG,3,1,1,06A0B1,1,2026/12/12,10:00:00.500,2026/12/12,10:00:00.510,,6500,,,-1.9400,30.0650,,,0,0,0,0
MSG,4,1,1,06A0B1,1,2026/12/12,10:00:00.600,2026/12/12,10:00:00.610,,,140,270,,,-64,,,,,0
MSG,3,1,1,06A0B1,1,2026/12/12,10:00:01.500,2026/12/12,10:00:01.510,,6475,,,-1.9400,30.0640,,,0,0,0,0
MSG,3,1,1,ZZZZZZ,1,2026/12/12,10:00:01.600,2026/12/12,10:00:01.610,,6475,,,-1.9400,30.0640,,,0,0,0,0
MSG,3,1,1,06A0B2,1,2026/12/12,10:00:01.700,2026/12/12,10:00:01.710,,6475,,,-95.0,30.0640,,,0,0,0,0
garbage line
STA,,5,179,400AE7,10103,2008/11/28,14:58:51.153,2008/11/28,14:58:51.153,RM
"""


def test_sbs_positions_become_adsb_detections_on_the_run_time_base():
    dets, errors = sbs_to_detections(SBS.splitlines(), "adsb1", source="feed.sbs")
    assert [d.t for d in dets] == pytest.approx([0.0, 1.0])
    assert all(d.icao24 == "06a0b1" and d.callsign == "RWD451" for d in dets)
    assert dets[0].alt_m == pytest.approx(6500 * 0.3048)
    # Each bad message is reported with its line and field; none is dropped silently.
    assert [(e.line, e.field) for e in errors] == [(5, "hex_ident"), (6, "lat"), (7, "message_type")]
    assert str(errors[0]).startswith("feed.sbs:5: hex_ident:")


def test_decoded_adsb_detections_pass_the_detections_validator_and_map_to_enu():
    dets, _ = sbs_to_detections(SBS.splitlines(), "adsb1")
    for d in dets:
        back = formats.detection_from_dict(formats.detection_to_dict(d), site=SITE)
        assert back == d
    o = GeodeticOrigin(*SITE.origin)
    enu = geodetic_to_enu(dets[0].lat, dets[0].lon, dets[0].alt_m, o)
    # 0.0031 deg north-west of the origin at the equator is ~345 m north, ~-334 m ... within a few metres
    assert enu[1] == pytest.approx((-1.9400 + 1.9441) * np.pi / 180 * 6378137.0, rel=0.01)


def test_aircraft_json_prefers_geometric_altitude_and_skips_stale_and_ground():
    now = 1_797_000_000.0
    doc = {"now": now, "aircraft": [
        {"hex": "06a0b1", "flight": "RWD451  ", "lat": -1.95, "lon": 30.05, "alt_baro": 6500, "alt_geom": 6600, "seen_pos": 0.4},
        {"hex": "06a0b2", "lat": -1.95, "lon": 30.05, "alt_baro": 3000, "seen_pos": 30.0},  # stale
        {"hex": "06a0b3", "lat": -1.95, "lon": 30.05, "alt_baro": "ground"},
        {"hex": "06a0b4", "alt_baro": 3000},  # no position yet
        {"hex": "06a0b5", "lat": "x", "lon": 30.05, "alt_baro": 3000},
    ]}
    dets, errors = aircraft_json_to_detections(json.dumps(doc), "adsb1", t0_epoch_s=now - 100.0)
    assert len(dets) == 1
    d = dets[0]
    assert d.t == pytest.approx(99.6) and d.alt_m == pytest.approx(6600 * 0.3048) and d.callsign == "RWD451"
    assert [e.field for e in errors] == ["aircraft[4].lat"]
    assert aircraft_json_to_detections("{not json", "adsb1", 0.0)[1][0].field == "json"


def test_yolo_boxes_become_pixel_bboxes_and_bad_rows_are_reported():
    cam = Sensor(id="cam1", type="camera", position=(0.0, 0.0, 5.0), orientation=Orientation(10.0, 5.0, 0.0),
                 intrinsics=Intrinsics(1000, 1000, 960, 540, 1920, 1080), sigma_px=2.0)
    rows = [(0, 0.5, 0.5, 0.01, 0.02, 0.9), (1, 0.2, 0.3, 0.05, 0.05, 1.7), (0, 0.999, 0.5, 0.1, 0.1, 0.5)]
    dets, errors = yolo_boxes_to_detections(rows, cam, t_s=3.0, class_names=["drone", "bird"])
    assert len(dets) == 1
    assert dets[0].bbox == pytest.approx((950.4, 529.2, 969.6, 550.8))
    assert dets[0].bbox_centre == pytest.approx((960.0, 540.0)) and dets[0].cls == "drone"
    assert errors[0].startswith("row 1: confidence") and "outside" in errors[1]
    site = Site(sensors=(cam,))
    assert formats.detection_from_dict(formats.detection_to_dict(dets[0]), site=site) == dets[0]

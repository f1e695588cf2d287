"""A camera's reports go only to tracks whose object it can see (``camera_detectability``).

A radar tracks a drone hovering 500 m north; a camera beside the radar looks at it. A 0.45 m
drone spans 0.9 px there at fx = 1000, under the detector's 2 px, so the camera never reports
it. A clutter box the detector produces one pixel-sigma from the track's projection is, by
its centre alone, far likelier the drone's than clutter (the camera's 0.06 deg pixels), and a
track that takes it is pulled onto the clutter's ray. With the span posterior the camera's P_D
for that track has fallen with every frame that covered it and saw nothing, and the clutter is
left alone. A drone 80 m out (5.6 px) is seen every frame, and its track keeps taking the
camera's reports. And a radar-born track that the camera sees waits for the radar's next
scan to be located (``confirm.wait_for_radar_scan``), rather than being dropped when the
camera's five frames have used up its M-of-N window.
"""
import numpy as np
import pytest
from droneshield.core.camera import Intrinsics
from droneshield.core.types import Detection, Orientation, Sensor, Site

from droneshield.tracking import Tracker, TrackerConfig

SPAN_M = 0.45


def _site():
    radar = Sensor("rad", "radar", (0.0, 0.0, 2.0), sigma_az_deg=1.0, sigma_el_deg=1.0, sigma_range_m=5.0,
                   p_detect=0.95, clutter_per_scan=1.0, max_range_m=3000.0, scan_period_s=1.0)
    cam = Sensor("cam", "camera", (0.0, 0.0, 2.0), orientation=Orientation(0.0, 0.0, 0.0),
                 intrinsics=Intrinsics(1000.0, 1000.0, 640.0, 360.0, 1280, 720, (0.0, 0.0, 0.0, 0.0, 0.0)),
                 sigma_px=2.0, p_detect=0.95, clutter_per_scan=0.5, max_range_m=1500.0, scan_period_s=0.1)
    return Site(sensors=(radar, cam))


def _radar_det(p, t, k, rng):
    d = np.asarray(p, float) - np.array([0.0, 0.0, 2.0])
    r = float(np.linalg.norm(d))
    az = float(np.degrees(np.arctan2(d[0], d[1])) % 360.0)
    el = float(np.degrees(np.arcsin(d[2] / r)))
    return Detection(t=t, sensor="rad", id=f"r{k}", az_deg=az + rng.normal(0, 1.0), el_deg=el + rng.normal(0, 1.0),
                     range_m=r + rng.normal(0, 5.0))


def _box(site, p, t, did, rng, width_px=None):
    cam = site.sensors[1].camera_model()
    (u, v), = cam.project(np.asarray(p, float)[None])[0]
    depth = float(cam.to_camera(np.asarray(p, float)[None])[0, 2])
    w = 1000.0 * SPAN_M / depth if width_px is None else width_px
    u, v = u + rng.normal(0, 2.0), v + rng.normal(0, 2.0)
    return Detection(t=t, sensor="cam", id=did, bbox=(u - w / 2, v - 0.3 * w, u + w / 2, v + 0.3 * w), cls="drone")


def _run(target, camera_sees, config=None, clutter_at_s=None, seconds=12):
    """Radar at 1 Hz, camera at 10 Hz; the camera reports the drone only if ``camera_sees``.
    At ``clutter_at_s`` one clutter box lands 1 px-sigma beside the track's projection."""
    site = _site()
    tr = Tracker(site, config=config)
    rng = np.random.default_rng(3)
    took_clutter, cam_used, last = False, 0, None
    for k in range(10 * seconds):
        t = 0.1 * k
        dets = []
        if k % 10 == 0:
            dets.append(_radar_det(target, t + 0.05, k, rng))
        if camera_sees:
            dets.append(_box(site, target, t, f"c{k}", rng))
        else:  # the detector's clutter elsewhere in the frame: the tracker learns of the frame
            dets.append(Detection(t=t, sensor="cam", id=f"bg{k}", bbox=(5.0, 5.0, 9.0, 7.0), cls="bird"))
        if clutter_at_s is not None and abs(t - clutter_at_s) < 1e-9 and last is not None:
            fake = np.asarray(last.state[:3]) + np.array([6.0, 0.0, 4.0])  # ~1-2 px-sigma off at 500 m
            dets.append(_box(site, fake, t, "clutter", rng, width_px=6.0))
        for s in tr.process(dets):
            if s.status != "confirmed":
                continue
            last = s
            used = set(s.detections or ())
            took_clutter |= "clutter" in used
            cam_used += sum(1 for d in used if d.startswith("c") and d != "clutter")
            assert not any(d.startswith("bg") for d in used)
    return took_clutter, cam_used, last


@pytest.mark.parametrize("enabled, takes_it", [(True, False), (False, True)])
def test_clutter_beside_a_track_the_camera_cannot_see_is_left_alone(enabled, takes_it):
    target = (0.0, 500.0, 60.0)
    assert 1000.0 * SPAN_M / 500.0 < 2.0  # under the detector's smallest box
    cfg = TrackerConfig.from_dict({"camera_detectability": {"enabled": enabled}})
    took, _, last = _run(target, camera_sees=False, config=cfg, clutter_at_s=8.0)
    assert last is not None
    assert took is takes_it
    if not takes_it:
        assert np.linalg.norm(np.asarray(last.state[:3]) - target) < 25.0


def test_a_drone_the_camera_sees_keeps_its_camera_updates():
    target = (0.0, 80.0, 10.0)
    assert 1000.0 * SPAN_M / 80.0 > 2.0
    _, cam_used, last = _run(target, camera_sees=True, seconds=6)
    off = TrackerConfig.from_dict({"camera_detectability": {"enabled": False}})
    _, cam_used_off, _ = _run(target, camera_sees=True, config=off, seconds=6)
    assert last is not None
    assert cam_used > 15  # every frame after confirmation (about 2 s of radar scans)
    assert cam_used == cam_used_off


def test_the_span_posterior_learns_that_a_far_object_is_small():
    from scipy.special import logsumexp

    tr = Tracker(_site())
    rng = np.random.default_rng(0)
    target = (0.0, 500.0, 60.0)
    for k in range(60):
        dets = [_radar_det(target, 0.1 * k + 0.05, k, rng)] if k % 10 == 0 else []
        tr.process(dets + [Detection(t=0.1 * k, sensor="cam", id=f"x{k}", bbox=(5.0, 5.0, 9.0, 7.0), cls="bird")])
    c = tr._cols
    i = int(np.argmax(c["n_loc"]))
    lw = c["span_lw"][i, 0]
    assert logsumexp(lw) == pytest.approx(0.0, abs=1e-9)
    spans = np.exp(tr._span_log_m)
    # spans the detector would have seen at 500 m (>= 2 px x 500 m / 1000 px = 1 m) are ruled out
    assert np.exp(lw[spans >= 1.5]).sum() < 1e-3
    assert np.exp(lw[spans <= 0.6]).sum() > 0.5


def test_min_object_px_round_trips_through_site_json(tmp_path):
    from droneshield.core.formats import read_site, write_site

    site = _site()
    cam = site.sensors[1]
    assert cam.min_object_px == 2.0
    site2 = Site(sensors=(site.sensors[0], Sensor(**{**cam.__dict__, "min_object_px": 8.0})))
    write_site(tmp_path / "site.json", site2)
    back = read_site(tmp_path / "site.json")
    assert back.sensors[1].min_object_px == 8.0
    assert back.sensors[0].min_object_px == 2.0


def test_bad_camera_detectability_config_is_an_error():
    with pytest.raises(ValueError, match="camera_detectability"):
        TrackerConfig.from_dict({"camera_detectability": {"span_min_m": 5.0, "span_max_m": 1.0}})
    with pytest.raises(ValueError, match="unknown camera_detectability"):
        TrackerConfig.from_dict({"camera_detectability": {"min_px": 3}})


def test_a_drone_coming_into_view_is_not_locked_out_by_its_misses():
    # 450 m out (0.9 px, unseen for 10 s) flying in at 15 m/s: seen from 225 m (2 px) on.
    site = _site()
    tr = Tracker(site)
    rng = np.random.default_rng(5)
    p0, v = np.array([0.0, 450.0, 40.0]), np.array([0.0, -15.0, 0.0])
    seen_frames, used = 0, set()
    for k in range(250):
        t = 0.1 * k
        p = p0 + v * t
        dets = [_radar_det(p, t + 0.05, k, rng)] if k % 10 == 0 else []
        depth = float(site.sensors[1].camera_model().to_camera(p[None])[0, 2])
        if 1000.0 * SPAN_M / depth >= 2.0:
            dets.append(_box(site, p, t, f"c{k}", rng))
            seen_frames += 1
        else:
            dets.append(Detection(t=t, sensor="cam", id=f"bg{k}", bbox=(5.0, 5.0, 9.0, 7.0), cls="bird"))
        for s in tr.process(dets):
            if s.status == "confirmed":
                used |= {d for d in (s.detections or ()) if d.startswith("c")}
    assert seen_frames > 80
    assert len(used) > 0.8 * seen_frames


@pytest.mark.parametrize("wait", [True, False])
def test_a_radar_born_track_waits_for_the_radars_next_scan(wait):
    # A drone 150 m out, seen by the camera every frame (3 px) and by the 1 Hz radar. The
    # camera's five frames pass before the radar's second report can locate the track.
    site = _site()
    cfg = TrackerConfig.from_dict({"confirm": {"wait_for_radar_scan": wait}})
    tr = Tracker(site, config=cfg)
    rng = np.random.default_rng(7)
    target = (0.0, 150.0, 20.0)
    first = None
    for k in range(40):
        t = 0.1 * k
        dets = [_radar_det(target, t + 0.05, k, rng)] if k % 10 == 0 else []
        dets.append(_box(site, target, t, f"c{k}", rng))
        for s in tr.process(dets):
            if s.status == "confirmed" and first is None:
                first = s.t
    if wait:
        assert first is not None and first < 1.2  # at the radar's second report
        assert tr.stats["tracks_started"] == 1
    else:  # dropped after five frames, reborn of the next radar report, dropped again ...
        assert tr.stats["tracks_started"] > 1
        assert first is None or first > 1.2

# One FHSS-linked attack drone runs in on asset A1 (impact at about t = 120 s)
# among benign traffic: a delivery and a photography drone, an airliner, birds.
name: attack
description: ATTACK_VECTOR on A1 with benign confusers, 120 s
duration_s: 120
dt_s: 0.1
seed: 1
area_radius_m: 1200
environment: {wind_beaufort: 3, time_of_day: day, weather: clear, acoustic_noise: suburban}
site:
  origin: {lat: -1.9441, lon: 30.0619, alt: 1567.0}
  assets:
    - {id: A1, position: [0, 0, 0], radius_m: 150}
    - {id: A2, position: [-500, 400, 0], radius_m: 80}
  sensors:
    - {id: rf1, type: rf, position: [0, 0, 5], sigma_az_deg: 2.0, sigma_el_deg: 4.0, p_detect: 0.9,
       clutter_per_scan: 0.2, max_range_m: 2500, scan_period_s: 0.5}
    - {id: rf2, type: rf, position: [800, 200, 5], sigma_az_deg: 2.5, p_detect: 0.85,
       clutter_per_scan: 0.2, max_range_m: 2500, scan_period_s: 0.5}
    - {id: ac1, type: acoustic, position: [-100, 150, 2], sigma_az_deg: 3.0, sigma_el_deg: 5.0, p_detect: 0.9,
       clutter_per_scan: 0.3, max_range_m: 800, scan_period_s: 0.25}
    - {id: cam1, type: camera, position: [0, 0, 10], orientation_deg: {yaw: 0, pitch: 5, roll: 0},
       intrinsics: {fx: 1100, fy: 1100, cx: 960, cy: 540, width: 1920, height: 1080},
       sigma_px: 2.0, p_detect: 0.95, clutter_per_scan: 0.5, max_range_m: 1500, scan_period_s: 0.1}
    - {id: rad1, type: radar, position: [0, 0, 8], sigma_az_deg: 1.0, sigma_el_deg: 1.0, sigma_range_m: 5.0,
       p_detect: 0.9, clutter_per_scan: 2.0, max_range_m: 3500, scan_period_s: 1.0}
    - {id: adsb1, type: adsb, position: [0, 0, 0], sigma_pos_m: 0.5, p_detect: 0.99, max_range_m: 50000,
       scan_period_s: 1.0}
objects:
  - {kind: drone, id: ATK, intent: ATTACK_VECTOR, target_asset: A1, rf_link: fhss}
  - {kind: drone, intent: CIVILIAN_DELIVERY, rf_link: standard}
  - {kind: drone, intent: AERIAL_PHOTOGRAPHY, rf_link: standard, start: [0, 500, 60]}
  - {kind: aircraft, callsign: RWD102, icao24: 06a0c2}
  - {kind: bird, count: 3}

# The April-2024 saturation scale: 300 drones at once with clutter, radar plus
# RF, acoustic, camera and ADS-B. `droneshield simulate --targets N` resizes the
# drone group (up to 1,000 and beyond) for the tracker's scaling table.
name: saturation-300
description: 300 simultaneous drones of random intent with clutter, 120 s
duration_s: 120
dt_s: 0.1
seed: 4
area_radius_m: 2000
environment: {wind_beaufort: 3, time_of_day: day, weather: clear, acoustic_noise: suburban}
site:
  origin: {lat: -1.9441, lon: 30.0619, alt: 1567.0}
  assets:
    - {id: A1, position: [0, 0, 0], radius_m: 150}
    - {id: A2, position: [800, 500, 0], radius_m: 100}
    - {id: A3, position: [-700, -600, 0], radius_m: 100}
  sensors:
    - {id: rad1, type: radar, position: [0, 0, 8], sigma_az_deg: 1.0, sigma_el_deg: 1.0, sigma_range_m: 5.0,
       p_detect: 0.9, clutter_per_scan: 10.0, max_range_m: 4000, scan_period_s: 1.0}
    - {id: rf1, type: rf, position: [0, 0, 5], sigma_az_deg: 2.0, sigma_el_deg: 4.0, p_detect: 0.85,
       clutter_per_scan: 1.0, max_range_m: 2500, scan_period_s: 1.0}
    - {id: rf2, type: rf, position: [900, -400, 5], sigma_az_deg: 2.5, p_detect: 0.85,
       clutter_per_scan: 1.0, max_range_m: 2500, scan_period_s: 1.0}
    - {id: ac1, type: acoustic, position: [200, 200, 2], sigma_az_deg: 3.0, sigma_el_deg: 5.0, p_detect: 0.9,
       clutter_per_scan: 1.0, max_range_m: 800, scan_period_s: 0.5}
    - {id: cam1, type: camera, position: [0, 0, 10], orientation_deg: {yaw: 45, pitch: 10, roll: 0},
       intrinsics: {fx: 1100, fy: 1100, cx: 960, cy: 540, width: 1920, height: 1080},
       sigma_px: 2.0, p_detect: 0.95, clutter_per_scan: 1.0, max_range_m: 1500, scan_period_s: 0.5}
    - {id: adsb1, type: adsb, position: [0, 0, 0], sigma_pos_m: 0.5, p_detect: 0.99, max_range_m: 50000,
       scan_period_s: 1.0}
objects:
  - {kind: drone, intent: random, count: 300, scalable: true}
  - {kind: aircraft, count: 2}
  - {kind: bird, count: 10}

# The built-in demo scenario: a few drones of mixed intent, a cooperative
# aircraft with ADS-B, two birds, RF + acoustic + camera + radar, two assets.
name: default
description: mixed intents, one aircraft, two birds, all five sensor types, 90 s
duration_s: 90
dt_s: 0.1
seed: 0
area_radius_m: 1200
environment: {wind_beaufort: 2, time_of_day: day, weather: clear, acoustic_noise: suburban}
site:
  origin: {lat: -1.9441, lon: 30.0619, alt: 1567.0}
  assets:
    - {id: A1, position: [0, 0, 0], radius_m: 100}
    - {id: A2, position: [450, 350, 0], radius_m: 80}
  sensors:
    - {id: rf1, type: rf, position: [0, 0, 5], sigma_az_deg: 2.0, sigma_el_deg: 4.0, p_detect: 0.9,
       clutter_per_scan: 0.2, max_range_m: 2000, scan_period_s: 0.5}
    - {id: rf2, type: rf, position: [700, -300, 5], sigma_az_deg: 2.5, p_detect: 0.85,
       clutter_per_scan: 0.2, max_range_m: 2000, scan_period_s: 0.5,
       dropouts: {rate_per_min: 1.0, mean_s: 5.0}}
    - {id: ac1, type: acoustic, position: [150, 200, 2], sigma_az_deg: 3.0, sigma_el_deg: 5.0, p_detect: 0.9,
       clutter_per_scan: 0.3, max_range_m: 800, scan_period_s: 0.25, speed_of_sound_mps: 343}
    - {id: cam1, type: camera, position: [0, 0, 10], orientation_deg: {yaw: 30, pitch: 8, roll: 0},
       intrinsics: {fx: 1100, fy: 1100, cx: 960, cy: 540, width: 1920, height: 1080,
                    distortion: [-0.05, 0.01, 0.0, 0.0, 0.0]},
       sigma_px: 2.0, p_detect: 0.95, clutter_per_scan: 0.5, max_range_m: 1500, scan_period_s: 0.1}
    - {id: rad1, type: radar, position: [0, 0, 8], sigma_az_deg: 1.0, sigma_el_deg: 1.0, sigma_range_m: 5.0,
       p_detect: 0.9, clutter_per_scan: 2.0, max_range_m: 3000, scan_period_s: 1.0}
    - {id: adsb1, type: adsb, position: [0, 0, 0], sigma_pos_m: 0.5, p_detect: 0.99, max_range_m: 50000,
       scan_period_s: 1.0}
objects:
  - {kind: drone, intent: CIVILIAN_DELIVERY}
  - {kind: drone, intent: AERIAL_PHOTOGRAPHY, start: [200, 346, 80]}
  - {kind: drone, intent: ATTACK_VECTOR, target_asset: A1}
  - {kind: drone, intent: AREA_RECONNAISSANCE}
  - {kind: aircraft, callsign: RWD451, icao24: 06a0b1}
  - {kind: bird, count: 2}

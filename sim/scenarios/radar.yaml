# Radar only, ~50 drones and clutter: the scenario the tracker benchmark runs
# through both DroneShield and Stone Soup. `--targets N` resizes it.
name: radar
description: one az/el/range radar, 50 drones of random intent, clutter, 120 s
duration_s: 120
dt_s: 0.1
seed: 5
area_radius_m: 2000
environment: {wind_beaufort: 2, time_of_day: day, weather: clear, acoustic_noise: suburban}
site:
  origin: {lat: -1.9441, lon: 30.0619, alt: 1567.0}
  assets:
    - {id: A1, position: [0, 0, 0], radius_m: 150}
    - {id: A2, position: [800, 500, 0], radius_m: 100}
  sensors:
    - {id: rad1, type: radar, position: [0, 0, 8], sigma_az_deg: 1.0, sigma_el_deg: 1.0, sigma_range_m: 5.0,
       p_detect: 0.9, clutter_per_scan: 3.0, max_range_m: 4000, scan_period_s: 1.0}
objects:
  - {kind: drone, intent: random, count: 50, scalable: true}

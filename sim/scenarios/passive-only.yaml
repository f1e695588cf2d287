# Passive sensing only: three azimuth-only RF direction finders and two acoustic
# az/el arrays on baselines of 400-600 m; no radar, camera or range. A handful
# of drones enter the coverage.
name: passive-only
description: 3 RF azimuth-only + 2 acoustic az/el arrays, 5 drones, 90 s
duration_s: 90
dt_s: 0.1
seed: 3
area_radius_m: 900
environment: {wind_beaufort: 2, time_of_day: night, weather: clear, acoustic_noise: rural}
site:
  origin: {lat: -1.9441, lon: 30.0619, alt: 1567.0}
  assets:
    - {id: A1, position: [300, 200, 0], radius_m: 80}
  sensors:
    - {id: rf1, type: rf, position: [0, 0, 3], sigma_az_deg: 1.5, p_detect: 0.9, clutter_per_scan: 0.1,
       max_range_m: 2500, scan_period_s: 0.5}
    - {id: rf2, type: rf, position: [600, 0, 3], sigma_az_deg: 1.5, p_detect: 0.9, clutter_per_scan: 0.1,
       max_range_m: 2500, scan_period_s: 0.5, phase_s: 0.17}
    - {id: rf3, type: rf, position: [300, 520, 3], sigma_az_deg: 1.5, p_detect: 0.9, clutter_per_scan: 0.1,
       max_range_m: 2500, scan_period_s: 0.5, phase_s: 0.33}
    - {id: ac1, type: acoustic, position: [150, 150, 2], sigma_az_deg: 2.0, sigma_el_deg: 3.0, p_detect: 0.9,
       clutter_per_scan: 0.2, max_range_m: 1000, scan_period_s: 0.2}
    - {id: ac2, type: acoustic, position: [450, 350, 2], sigma_az_deg: 2.0, sigma_el_deg: 3.0, p_detect: 0.9,
       clutter_per_scan: 0.2, max_range_m: 1000, scan_period_s: 0.2, phase_s: 0.1}
objects:
  - {kind: drone, intent: ATTACK_VECTOR, target_asset: A1, rf_link: fhss}
  - {kind: drone, intent: AREA_RECONNAISSANCE, rf_link: fhss}
  - {kind: drone, intent: PERIM_SURVEILLANCE, rf_link: standard}
  - {kind: drone, intent: CIVILIAN_DELIVERY, rf_link: standard, start: [300, 250, 40]}
  - {kind: drone, intent: AERIAL_PHOTOGRAPHY, rf_link: standard, start: [100, 400, 60]}

# A 10-drone wedge (20 m spacing) on a coordinated attack against A1; it closes
# into a diamond at t = 50 s and its strikers break off for the terminal run.
name: swarm-wedge-10
description: 10-drone wedge coordinated attack with a formation transition, 120 s
duration_s: 120
dt_s: 0.1
seed: 2
area_radius_m: 1500
environment: {wind_beaufort: 2, time_of_day: day, weather: clear, acoustic_noise: suburban}
site:
  origin: {lat: -1.9441, lon: 30.0619, alt: 1567.0}
  assets:
    - {id: A1, position: [0, 0, 0], radius_m: 120}
    - {id: A2, position: [600, -400, 0], radius_m: 80}
  sensors:
    - {id: rf1, type: rf, position: [0, 0, 5], sigma_az_deg: 2.0, sigma_el_deg: 4.0, p_detect: 0.9,
       clutter_per_scan: 0.2, max_range_m: 2500, scan_period_s: 0.5}
    - {id: rf2, type: rf, position: [800, 300, 5], sigma_az_deg: 2.5, p_detect: 0.85,
       clutter_per_scan: 0.2, max_range_m: 2500, scan_period_s: 0.5}
    - {id: ac1, type: acoustic, position: [100, -100, 2], sigma_az_deg: 3.0, sigma_el_deg: 5.0, p_detect: 0.9,
       clutter_per_scan: 0.3, max_range_m: 800, scan_period_s: 0.25}
    - {id: rad1, type: radar, position: [0, 0, 8], sigma_az_deg: 1.0, sigma_el_deg: 1.0, sigma_range_m: 5.0,
       p_detect: 0.9, clutter_per_scan: 2.0, max_range_m: 3500, scan_period_s: 1.0}
swarms:
  - {id: S1, size: 10, formation: wedge, collective_intent: coordinated_attack, spacing_m: 20,
     target_asset: A1, speed_mps: 11, transitions: [{t_s: 50, formation: diamond}]}
objects:
  - {kind: bird, count: 2}

# A 10-drone wedge at 20 m spacing flying east crosses a 5-drone column flying
# north over the site at about t = 60 s (10 m apart in altitude): the ID-switch test.
name: crossing-wedge
description: 10-drone wedge (20 m) crossing a 5-drone column, 120 s
duration_s: 120
dt_s: 0.1
seed: 6
area_radius_m: 1500
environment: {wind_beaufort: 2, time_of_day: day, weather: clear, acoustic_noise: suburban}
site:
  origin: {lat: -1.9441, lon: 30.0619, alt: 1567.0}
  assets:
    - {id: A1, position: [0, 0, 0], radius_m: 50}
    - {id: AE, position: [4000, 0, 0], radius_m: 100}
    - {id: AN, position: [0, 4000, 0], radius_m: 100}
  sensors:
    - {id: rad1, type: radar, position: [0, -400, 8], sigma_az_deg: 1.0, sigma_el_deg: 1.0, sigma_range_m: 5.0,
       p_detect: 0.9, clutter_per_scan: 2.0, max_range_m: 3000, scan_period_s: 1.0}
    - {id: rf1, type: rf, position: [-300, -300, 5], sigma_az_deg: 2.0, sigma_el_deg: 4.0, p_detect: 0.9,
       clutter_per_scan: 0.2, max_range_m: 2500, scan_period_s: 0.5}
    - {id: rf2, type: rf, position: [300, -300, 5], sigma_az_deg: 2.0, p_detect: 0.9,
       clutter_per_scan: 0.2, max_range_m: 2500, scan_period_s: 0.5}
swarms:
  - {id: W, size: 10, formation: wedge, collective_intent: coordinated_attack, spacing_m: 20,
     target_asset: AE, speed_mps: 10, start: [-600, 0, 80]}
  - {id: C, size: 5, formation: column, collective_intent: coordinated_attack, spacing_m: 30,
     target_asset: AN, speed_mps: 10, start: [0, -600, 90]}

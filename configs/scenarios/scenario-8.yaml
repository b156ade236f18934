# Paper scenario 8 (pop-up targets): 6 targets at the start, 6 forbidden
# zones, 3 UAVs; targets 7 and 8 pop up at t = 1000 s in the middle band.
# Expected: the planner replans at once and the new targets are visited soon
# after they appear. UAV assumptions: 25 m/s, 30 deg bank (R_min = 110 m).
name: scenario-8
duration_s: 3000
step_s: 1.0
region: {x_min: 0, y_min: 0, x_max: 10000, y_max: 8000}
origin: {lat_deg: 39.9, lon_deg: 32.8, alt_m: 900}
uavs:
  - {id: 1, x: 1000, y: 4000, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 2, x: 5000, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 3, x: 9000, y: 3000, heading_deg: 180, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 1500, y: 6500, radius_m: 300}
  - {id: 2, x: 1500, y: 1500, radius_m: 300}
  - {id: 3, x: 5000, y: 6800, radius_m: 300}
  - {id: 4, x: 5000, y: 1200, radius_m: 300}
  - {id: 5, x: 8500, y: 6500, radius_m: 300}
  - {id: 6, x: 8500, y: 1500, radius_m: 300}
  - {id: 7, x: 3200, y: 4000, radius_m: 300, appears_s: 1000}
  - {id: 8, x: 6800, y: 4000, radius_m: 300, appears_s: 1000}
forbidden:
  - {id: 1, x: 3000, y: 6000, radius_m: 500}
  - {id: 2, x: 3000, y: 2000, radius_m: 500}
  - {id: 3, x: 5000, y: 4000, radius_m: 700}
  - {id: 4, x: 7000, y: 6000, radius_m: 500}
  - {id: 5, x: 7000, y: 2000, radius_m: 500}
  - {id: 6, x: 9500, y: 4000, radius_m: 400}

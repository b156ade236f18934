# Paper scenario 4 (more complex regions): 10 targets, 9 forbidden zones, 5 UAVs.
# Two pairs of zones overlap (F1/F2 and F5/F6) and target 3 sits 300 m from
# zone 9, so planned paths must thread between zones and around merged
# obstacles. Expected: the planner behaves as in the simple scenarios, with no
# zone entered. UAV assumptions: 25 m/s, 30 deg bank (R_min = 110 m).
name: scenario-4
duration_s: 3000
step_s: 1.0
region: {x_min: 0, y_min: 0, x_max: 12000, y_max: 9000}
origin: {lat_deg: 39.9, lon_deg: 32.8, alt_m: 900}
uavs:
  - {id: 1, x: 500, y: 500, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 2, x: 3000, y: 200, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 3, x: 6000, y: 200, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 4, x: 9000, y: 200, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 5, x: 11500, y: 500, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 1500, y: 7500, radius_m: 300}
  - {id: 2, x: 4500, y: 8000, radius_m: 300}
  - {id: 3, x: 8000, y: 7600, radius_m: 300}
  - {id: 4, x: 10800, y: 7000, radius_m: 300}
  - {id: 5, x: 2500, y: 4500, radius_m: 300}
  - {id: 6, x: 6000, y: 4800, radius_m: 300}
  - {id: 7, x: 9500, y: 4200, radius_m: 300}
  - {id: 8, x: 1500, y: 1500, radius_m: 300}
  - {id: 9, x: 5000, y: 1300, radius_m: 300}
  - {id: 10, x: 9000, y: 1200, radius_m: 300}
forbidden:
  - {id: 1, x: 3000, y: 6200, radius_m: 700}
  - {id: 2, x: 3800, y: 6000, radius_m: 600}
  - {id: 3, x: 7500, y: 6000, radius_m: 800}
  - {id: 4, x: 4300, y: 3200, radius_m: 700}
  - {id: 5, x: 7200, y: 3000, radius_m: 600}
  - {id: 6, x: 7900, y: 3300, radius_m: 500}
  - {id: 7, x: 2800, y: 2600, radius_m: 500}
  - {id: 8, x: 10500, y: 5700, radius_m: 500}
  - {id: 9, x: 8000, y: 8600, radius_m: 350}

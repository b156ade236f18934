# Paper scenario 7 (UAV loss): 12 targets, 6 forbidden zones, 5 UAVs;
# UAVs 2 and 4 are lost at t = 1000 s. Expected: the three remaining UAVs
# take over the lost UAVs' targets and keep visiting them.
# Targets on a jittered 4 x 3 grid, zones between them.
# UAV assumptions: 25 m/s, 30 deg bank (R_min = 110 m).
name: scenario-7
duration_s: 3000
step_s: 1.0
region: {x_min: 0, y_min: 0, x_max: 12000, y_max: 9000}
origin: {lat_deg: 39.9, lon_deg: 32.8, alt_m: 900}
uavs:
  - {id: 1, x: 1000, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 2, x: 3500, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 3, x: 6000, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 4, x: 8500, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 5, x: 11000, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 1500, y: 1800, radius_m: 300}
  - {id: 2, x: 4500, y: 1500, radius_m: 300}
  - {id: 3, x: 7600, y: 1700, radius_m: 300}
  - {id: 4, x: 10500, y: 1500, radius_m: 300}
  - {id: 5, x: 1400, y: 4600, radius_m: 300}
  - {id: 6, x: 4600, y: 4400, radius_m: 300}
  - {id: 7, x: 7400, y: 4600, radius_m: 300}
  - {id: 8, x: 10600, y: 4500, radius_m: 300}
  - {id: 9, x: 1500, y: 7500, radius_m: 300}
  - {id: 10, x: 4500, y: 7700, radius_m: 300}
  - {id: 11, x: 7500, y: 7400, radius_m: 300}
  - {id: 12, x: 10500, y: 7600, radius_m: 300}
forbidden:
  - {id: 1, x: 3000, y: 3000, radius_m: 600}
  - {id: 2, x: 6000, y: 6000, radius_m: 700}
  - {id: 3, x: 9000, y: 3000, radius_m: 600}
  - {id: 4, x: 3000, y: 6000, radius_m: 500}
  - {id: 5, x: 9000, y: 6000, radius_m: 500}
  - {id: 6, x: 6000, y: 2800, radius_m: 500}
events:
  - {t_s: 1000, lose_uav: 2}
  - {t_s: 1000, lose_uav: 4}

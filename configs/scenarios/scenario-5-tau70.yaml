# Paper scenario 5 (the effect of the time constant), variant tau_6 = 70 s.
# 10 targets, 5 forbidden zones, 4 UAVs; every other tau is 100 s.
# UAV 4 works the east side: after target 5 it can go on to target 7 (closer)
# or to target 6 (farther, behind zone 3). The paper: with tau_6 = 100 UAV 4
# goes to 7; with 70 it turns to 6 midway; with 55 it turns to 6 earlier.
# The three files differ only in target 6's tau_s.
# UAV assumptions: 25 m/s, 30 deg bank (R_min = 110 m).
name: scenario-5-tau70
duration_s: 3000
step_s: 1.0
region: {x_min: 0, y_min: 0, x_max: 12000, y_max: 8000}
origin: {lat_deg: 39.9, lon_deg: 32.8, alt_m: 900}
uavs:
  - {id: 1, x: 1000, y: 4000, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 2, x: 3500, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 3, x: 6000, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 4, x: 9000, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 1500, y: 6500, radius_m: 300}
  - {id: 2, x: 1500, y: 2000, radius_m: 300}
  - {id: 3, x: 4500, y: 6500, radius_m: 300}
  - {id: 4, x: 4500, y: 1500, radius_m: 300}
  - {id: 5, x: 9000, y: 2000, radius_m: 300}
  - {id: 6, x: 8000, y: 5500, radius_m: 300, tau_s: 70}
  - {id: 7, x: 10500, y: 4000, radius_m: 300}
  - {id: 8, x: 6500, y: 7000, radius_m: 300}
  - {id: 9, x: 11000, y: 7000, radius_m: 300}
  - {id: 10, x: 6500, y: 3500, radius_m: 300}
forbidden:
  - {id: 1, x: 3000, y: 4300, radius_m: 700}
  - {id: 2, x: 6000, y: 5200, radius_m: 600}
  - {id: 3, x: 8700, y: 3700, radius_m: 500}
  - {id: 4, x: 11000, y: 5500, radius_m: 500}
  - {id: 5, x: 2200, y: 800, radius_m: 400}

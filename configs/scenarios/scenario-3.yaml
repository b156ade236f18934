# Paper scenario 3 (as many UAVs as targets): 5 targets, 5 UAVs, 3 zones.
# Expected: each UAV is assigned its own target and stays around it. The
# targets are small (radius 150 m) against the UAVs' turn circle
# (R_min = 175 m: 25 m/s at 20 deg bank), so a UAV cannot stay inside its
# target continuously and keeps re-entering it (paper Figure 13); rule 1
# shapes the loops (Figure 15). Targets are >= 4 km apart, each UAV starts
# 1.2 km south of its own target heading north.
name: scenario-3
duration_s: 3000
step_s: 1.0
region: {x_min: 0, y_min: 0, x_max: 12000, y_max: 8000}
origin: {lat_deg: 39.9, lon_deg: 32.8, alt_m: 900}
uavs:
  - {id: 1, x: 2000, y: 4800, heading_deg: 0, speed_mps: 25, max_bank_deg: 20}
  - {id: 2, x: 6000, y: 5300, heading_deg: 0, speed_mps: 25, max_bank_deg: 20}
  - {id: 3, x: 10000, y: 4800, heading_deg: 0, speed_mps: 25, max_bank_deg: 20}
  - {id: 4, x: 3500, y: 800, heading_deg: 0, speed_mps: 25, max_bank_deg: 20}
  - {id: 5, x: 8500, y: 800, heading_deg: 0, speed_mps: 25, max_bank_deg: 20}
targets:
  - {id: 1, x: 2000, y: 6000, radius_m: 150}
  - {id: 2, x: 6000, y: 6500, radius_m: 150}
  - {id: 3, x: 10000, y: 6000, radius_m: 150}
  - {id: 4, x: 3500, y: 2000, radius_m: 150}
  - {id: 5, x: 8500, y: 2000, radius_m: 150}
forbidden:
  - {id: 1, x: 4000, y: 4300, radius_m: 700}
  - {id: 2, x: 8000, y: 4300, radius_m: 700}
  - {id: 3, x: 6000, y: 1500, radius_m: 600}

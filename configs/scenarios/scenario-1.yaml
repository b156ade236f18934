# Paper scenario 1 (basic): 4 targets, 2 forbidden zones, 2 UAVs.
# Expected: one UAV serves targets {1, 2}, the other {3, 4}.
# Geometry is ours (the paper gives counts, not coordinates): targets 1, 2 on
# the west side and 3, 4 on the east side, each pair separated by a forbidden
# zone that sits on the straight line between them, so every cycle needs a
# detour. UAV assumptions: 25 m/s, 30 deg bank (R_min = 110 m).
name: scenario-1
duration_s: 3000
step_s: 1.0
region: {x_min: 0, y_min: 0, x_max: 10000, y_max: 6000}
origin: {lat_deg: 39.9, lon_deg: 32.8, alt_m: 900}
uavs:
  - {id: 1, x: 4000, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 2, x: 6000, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 2000, y: 4800, radius_m: 300, info: 1.0, tau_s: 100}
  - {id: 2, x: 2000, y: 1200, radius_m: 300, info: 1.0, tau_s: 100}
  - {id: 3, x: 8000, y: 4800, radius_m: 300, info: 1.0, tau_s: 100}
  - {id: 4, x: 8000, y: 1200, radius_m: 300, info: 1.0, tau_s: 100}
forbidden:
  - {id: 1, x: 2000, y: 3000, radius_m: 700}
  - {id: 2, x: 8000, y: 3000, radius_m: 700}

# Paper scenario 6 (moving targets): 5 moving + 1 stationary target,
# 4 forbidden zones, 3 UAVs. The paper's target headings (w.r.t. north)
# -90, -60, -30, 0, 45, 90 deg are compass 270, 300, 330, 0, 45, 90 here, and
# its speeds 15, 10, 10, 0, 5, 5 ft/s are 4.572, 3.048, 3.048, 0, 1.524,
# 1.524 m/s (target 4 is the stationary one). Targets reflect off the region
# edges and, as the paper assumes ("targets must not fly over the FRs"),
# bounce off the forbidden zones. Expected (paper): UAV 1 serves targets
# 5 and 6, UAV 2 serves 1 and 2, UAV 3 serves 3 and 4.
# UAV assumptions: 25 m/s, 30 deg bank (R_min = 110 m).
name: scenario-6
duration_s: 3000
step_s: 1.0
region: {x_min: 0, y_min: 0, x_max: 12000, y_max: 8000}
origin: {lat_deg: 39.9, lon_deg: 32.8, alt_m: 900}
uavs:
  - {id: 1, x: 10000, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 2, x: 1500, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 3, x: 6000, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 3000, y: 6500, radius_m: 300, speed_mps: 4.572, heading_deg: 270}
  - {id: 2, x: 2000, y: 4500, radius_m: 300, speed_mps: 3.048, heading_deg: 300}
  - {id: 3, x: 6000, y: 2500, radius_m: 300, speed_mps: 3.048, heading_deg: 330}
  - {id: 4, x: 6500, y: 5000, radius_m: 300, speed_mps: 0, heading_deg: 0}
  - {id: 5, x: 9500, y: 2000, radius_m: 300, speed_mps: 1.524, heading_deg: 45}
  - {id: 6, x: 10000, y: 5500, radius_m: 300, speed_mps: 1.524, heading_deg: 90}
forbidden:
  - {id: 1, x: 4200, y: 3800, radius_m: 600}
  - {id: 2, x: 8000, y: 3500, radius_m: 600}
  - {id: 3, x: 8500, y: 7000, radius_m: 500}
  - {id: 4, x: 3000, y: 1500, radius_m: 500}

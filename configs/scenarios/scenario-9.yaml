# Paper "scenario 9" (its Figures 28-31 show pop-ups; its text numbers them
# scenario 8): here a richer mixed case combining every event type.
# 10 targets (3 and 8 move; 9 and 10 pop up at 800 s, 10 also moves),
# 7 forbidden zones (F1/F2 and F5/F6 overlap; target 4 sits 250 m from F4),
# 4 UAVs, UAV 3 is lost at 1500 s. Expected: no zone is entered, the pop-ups
# are picked up, UAV 3's targets are taken over.
# UAV assumptions: 25 m/s, 30 deg bank (R_min = 110 m); UAV 4 is a slower
# 20 m/s airframe with 25 deg bank (R_min = 87 m).
name: scenario-9
duration_s: 3000
step_s: 1.0
region: {x_min: 0, y_min: 0, x_max: 12000, y_max: 10000}
origin: {lat_deg: 39.9, lon_deg: 32.8, alt_m: 900}
uavs:
  - {id: 1, x: 500, y: 500, heading_deg: 45, speed_mps: 25, max_bank_deg: 30}
  - {id: 2, x: 6000, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 3, x: 11500, y: 500, heading_deg: 315, speed_mps: 25, max_bank_deg: 30}
  - {id: 4, x: 6000, y: 9700, heading_deg: 180, speed_mps: 20, max_bank_deg: 25}
targets:
  - {id: 1, x: 2000, y: 2500, radius_m: 300}
  - {id: 2, x: 6000, y: 2200, radius_m: 300}
  - {id: 3, x: 10000, y: 2500, radius_m: 300, speed_mps: 3.0, heading_deg: 0}
  - {id: 4, x: 2000, y: 6150, radius_m: 300}
  - {id: 5, x: 9800, y: 6200, radius_m: 300}
  - {id: 6, x: 2500, y: 8800, radius_m: 300}
  - {id: 7, x: 9500, y: 8800, radius_m: 300}
  - {id: 8, x: 6000, y: 7600, radius_m: 250, speed_mps: 2.0, heading_deg: 90, info: 2.0}
  - {id: 9, x: 4000, y: 4500, radius_m: 300, appears_s: 800, tau_s: 60}
  - {id: 10, x: 8200, y: 4300, radius_m: 300, appears_s: 800, speed_mps: 1.5, heading_deg: 200}
forbidden:
  - {id: 1, x: 4000, y: 2800, radius_m: 700}
  - {id: 2, x: 4700, y: 3300, radius_m: 600}
  - {id: 3, x: 6000, y: 5000, radius_m: 800}
  - {id: 4, x: 2000, y: 5300, radius_m: 300}
  - {id: 5, x: 8000, y: 2500, radius_m: 600}
  - {id: 6, x: 8700, y: 2900, radius_m: 500}
  - {id: 7, x: 4500, y: 7200, radius_m: 600}
events:
  - {t_s: 1500, lose_uav: 3}

# Three ArduPilot SITL ArduPlane instances (sim_vehicle.py -v ArduPlane -I0/-I1/-I2 --no-mavproxy,
# or `arduplane --instance N`): instance N serves TCP 5760 + 10*N and is MAVLink system N+1
# when SYSID_THISMAV is set so (param set SYSID_THISMAV 2 on instance 1, 3 on instance 2).
# The vehicles start on the ground: the GCS arms them in TAKEOFF, climbs, switches to GUIDED,
# flies a 90 degree calibration turn to measure the turn radius it plans with, and starts
# the mission clock at its first planning step. The origin must be SITL's home (CMAC).
mission: scenarios/scenario-2.yaml
origin: {lat_deg: -35.363261, lon_deg: 149.165230, alt_m: 584}
gcs: {system_id: 255, heartbeat_timeout_s: 3.0, signing_key_hex: null, command_timeout_s: 1.5}
vehicles:
  - {id: 1, connection: "tcp:127.0.0.1:5760", autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 150, on_exit: rtl}
  - {id: 2, connection: "tcp:127.0.0.1:5770", autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 150, on_exit: rtl}
  - {id: 3, connection: "tcp:127.0.0.1:5780", autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 150, on_exit: rtl}

# Three ArduPilot SITL ArduPlane instances (sim_vehicle.py -v ArduPlane -I0/-I1/-I2 --no-mavproxy,
# or `arduplane -I N --sysid N+1`, see docs/sitl.md): instance N serves TCP 5760 + 10*N and is
# MAVLink system N+1 when MAV_SYSID is set so (ArduPilot 4.7 renamed SYSID_THISMAV to MAV_SYSID:
# `--sysid 2` on instance 1, or param set MAV_SYSID 2; before 4.7, SYSID_THISMAV).
# The vehicles start on the ground: the GCS arms them in TAKEOFF, climbs, switches to GUIDED,
# flies a 90 degree calibration turn to measure the turn radius it plans with, and starts
# the mission clock at its first planning step. The origin must be SITL's home (CMAC).
# fence: and failsafe: are left at their defaults (on): the zones become the autopilot's
# exclusion fence, and a GCS silent for FS_LONG_TIMEOUT (5 s of the vehicle's clock) makes
# each aircraft RTL to a zone-clear rally point near it (docs/safety.md).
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

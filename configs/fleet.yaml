# Three uavplan-mock vehicles on paper scenario 2 (scenario 1's geometry with a third UAV).
# Start the mock first (make demo does both):
#   uavplan-mock --scenario configs/scenarios/scenario-2.yaml --speedup 25
#   uavplan-gcs --fleet configs/fleet.yaml --log-dir out/gcs
# The mock spawns the scenario's UAVs airborne 100 m above home, so altitude_m is 100.
# Its vehicles fly the ArduPlane-like model, whose effective turn radius link.turning
# predicts exactly; no calibration turn is needed (calibrate_turn: false).
mission: scenarios/scenario-2.yaml
gcs: {system_id: 255, heartbeat_timeout_s: 3.0, signing_key_hex: null}
# The autopilot's GCS failsafe counts the vehicle's clock: the mock flies at 25x here, so
# the default FS_LONG_TIMEOUT of 5 s would be 0.2 s of host time and any stall of this
# process would send the vehicles to RTL. 60 vehicle-s is 2.4 host-s; real aircraft keep 5 s.
failsafe: {long_timeout_s: 60}
vehicles:
  - {id: 1, connection: "tcp:127.0.0.1:5760", autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 100, calibrate_turn: false}
  - {id: 2, connection: "tcp:127.0.0.1:5770", autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 100, calibrate_turn: false}
  - {id: 3, connection: "tcp:127.0.0.1:5780", autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 100, calibrate_turn: false}

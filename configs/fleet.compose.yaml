# compose.yaml's gcs service: the three vehicles of the `mock` service, reached by its
# compose-network host name. Same vehicles as fleet.yaml.
mission: scenarios/scenario-2.yaml
gcs: {system_id: 255, heartbeat_timeout_s: 3.0, signing_key_hex: null}
# The autopilot's GCS failsafe counts the vehicle's clock: the mock flies at 25x here, so
# the default FS_LONG_TIMEOUT of 5 s would be 0.2 s of host time and any stall of this
# process would send the vehicles to RTL. 60 vehicle-s is 2.4 host-s; real aircraft keep 5 s.
failsafe: {long_timeout_s: 60}
vehicles:
  - {id: 1, connection: "tcp:mock:5760", autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 100, calibrate_turn: false}
  - {id: 2, connection: "tcp:mock:5770", autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 100, calibrate_turn: false}
  - {id: 3, connection: "tcp:mock:5780", autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 100, calibrate_turn: false}

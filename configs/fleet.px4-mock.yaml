# Two PX4-like uavplan-mock vehicles on paper scenario 1, laid out as PX4 SITL's instances.
# Start the mock first:
#   uavplan-mock --autopilot px4 --scenario configs/scenarios/scenario-1.yaml --speedup 10
#   uavplan-gcs --fleet configs/fleet.px4-mock.yaml --log-dir out/gcs
# Vehicle i is MAVLink system i+1; its GCS link listens on UDP 18570+i and answers only the
# first address:port that talks to it (for the life of the process), so each connection
# keeps one local port. Until a peer talks, every vehicle sends to 127.0.0.1:14550.
# The mock spawns the scenario's UAVs airborne 100 m above home, armed, in Hold
# (AUTO_LOITER), so altitude_m is 100.
# PX4 acts on a lost data link with NAV_DLL_ACT after COM_DL_LOSS_T vehicle-seconds, and on
# missing OFFBOARD setpoints with COM_OBL_RC_ACT after COM_OF_LOSS_T (see docs/mock-px4.md).
mission: scenarios/scenario-1.yaml
gcs: {system_id: 255, heartbeat_timeout_s: 3.0, signing_key_hex: null}
vehicles:
  - {id: 1, connection: "udpout:127.0.0.1:18570", autopilot: px4-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 100, calibrate_turn: false}
  - {id: 2, connection: "udpout:127.0.0.1:18571", autopilot: px4-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 100, calibrate_turn: false}

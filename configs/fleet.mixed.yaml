# A mixed fleet: two ArduPlane SITL instances (TCP 5760 and 5770, systems 1 and 2, as in
# fleet.sitl.yaml) and one PX4 SITL instance (instance 2: system 3 on UDP 18572, as in
# fleet.px4.yaml) fly one mission. Each vehicle names its autopilot; the GCS checks it
# against the heartbeat (HEARTBEAT.autopilot 3 ArduPilot, 12 PX4) and stops with exit 2
# on a mismatch. The two families differ in their guided mode (GUIDED vs OFFBOARD), their
# steering (43002 courses vs streamed position setpoints) and their failsafe parameters;
# the planner sees only each vehicle's speed and measured turn radius (docs/px4.md).
# All instances must share the mission's origin region: start each at its UAV's point.
mission: scenarios/scenario-2.yaml
gcs: {system_id: 255, heartbeat_timeout_s: 5.0, command_timeout_s: 2.0}
failsafe: {long_timeout_s: 30}
vehicles:
  - {id: 1, connection: "tcp:127.0.0.1:5760", autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 120}
  - {id: 2, connection: "tcp:127.0.0.1:5770", autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 120}
  - {id: 3, connection: "udpout:127.0.0.1:18572", system_id: 3, autopilot: px4-plane,
     speed_mps: 22, max_bank_deg: 45, altitude_m: 110,
     parameters: {SIH_T_MAX: 20, FW_AIRSPD_MIN: 15, FW_AIRSPD_TRIM: 22, FW_AIRSPD_MAX: 28,
                  FW_THR_TRIM: 0.62, MIS_TAKEOFF_ALT: 110, NAV_LOITER_RAD: 100}}

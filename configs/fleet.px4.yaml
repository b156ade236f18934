# Three PX4 fixed-wing vehicles: PX4 SITL with its SIH simulator (airframe 10041,
# sihsim_airplane), instances 0, 1, 2 (docs/px4.md). Instance i is MAVLink system i+1 and
# listens on UDP 18570+i; it answers only the first peer that talks to it, so each vehicle
# has its own udpout link (one local port for the GCS's life). Start each instance with
# its home at the scenario's UAV start point (PX4_PARAM_SIH_LOC_LAT0/LON0, see
# docs/px4.md). The GCS takes each off from the ground (MANUAL 2 s, NAV_TAKEOFF, arm),
# holds it at altitude_m, flies a calibration turn, then steers it in OFFBOARD with
# position setpoints 3 s ahead on the planned path, streamed at 20 Hz of its clock (the
# px4-plane default, `guidance: offboard`; `guidance: reposition` steers it in Hold with
# DO_REPOSITION points instead). `parameters:` are set before take-off: SIH_T_MAX is the
# simulator's thrust (SITL only); the airspeeds are what flying at 22 m/s needs.
# fence: and failsafe: are on by default: the zones become PX4's geofence (GF_ACTION
# Return), and a GCS silent for COM_DL_LOSS_T = failsafe.long_timeout_s makes each
# vehicle Hold where it is (NAV_DLL_ACT 1), and so do setpoints that stop for
# COM_OF_LOSS_T (COM_OBL_RC_ACT 5); the previous values are restored at the end.
mission: scenarios/scenario-2.yaml
gcs: {system_id: 255, heartbeat_timeout_s: 5.0, command_timeout_s: 2.0}
failsafe: {long_timeout_s: 30}
vehicles:
  - {id: 1, connection: "udpout:127.0.0.1:18570", system_id: 1, autopilot: px4-plane,
     speed_mps: 22, max_bank_deg: 45, altitude_m: 110,
     parameters: {SIH_T_MAX: 20, FW_AIRSPD_MIN: 15, FW_AIRSPD_TRIM: 22, FW_AIRSPD_MAX: 28,
                  FW_THR_TRIM: 0.62, MIS_TAKEOFF_ALT: 110, NAV_LOITER_RAD: 100}}
  - {id: 2, connection: "udpout:127.0.0.1:18571", system_id: 2, autopilot: px4-plane,
     speed_mps: 22, max_bank_deg: 45, altitude_m: 110,
     parameters: {SIH_T_MAX: 20, FW_AIRSPD_MIN: 15, FW_AIRSPD_TRIM: 22, FW_AIRSPD_MAX: 28,
                  FW_THR_TRIM: 0.62, MIS_TAKEOFF_ALT: 110, NAV_LOITER_RAD: 100}}
  - {id: 3, connection: "udpout:127.0.0.1:18572", system_id: 3, autopilot: px4-plane,
     speed_mps: 22, max_bank_deg: 45, altitude_m: 110,
     parameters: {SIH_T_MAX: 20, FW_AIRSPD_MIN: 15, FW_AIRSPD_TRIM: 22, FW_AIRSPD_MAX: 28,
                  FW_THR_TRIM: 0.62, MIS_TAKEOFF_ALT: 110, NAV_LOITER_RAD: 100}}

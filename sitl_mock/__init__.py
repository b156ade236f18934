"""uavplan.sitl_mock: mock ArduPlane-like MAVLink vehicles (asyncio), `uavplan-mock`.

A stand-in for ArduPilot SITL (ArduPlane) that standard clients accept: vehicle i
is MAVLink system i+1, component 1, on TCP port base + 10*i; HEARTBEAT says
FIXED_WING / ARDUPILOTMEGA with ArduPlane's custom mode numbers and base_mode
flags. Modules:

- `vehicle`   autopilot state machine (modes, arming, takeoff, guided targets) and
              `Fleet`, which integrates every vehicle with one `planner.kinematics`
              model per physics step of simulated time;
- `protocol`  MAVLink handlers with ArduPlane's results, parameter protocol, streams;
- `telemetry` message builders and default rates; `params` the parameter table;
- `px4`       the PX4 personality (`--autopilot px4`): PX4 heartbeat, custom modes,
              Commander's answers, OFFBOARD, PX4 parameters, PX4 SITL's UDP ports
              (docs/mock-px4.md);
- `faults`    kill / outage / loss / latency; `clock` the simulated clock;
- `server`    `MockServer` (async context manager): endpoints, loop, trace;
- `cli`       `uavplan-mock`.

Behaviour choices (closest to a real aircraft waiting for a GCS):
- `--scenario` spawns every UAV airborne, armed, 100 m above home, in CRUISE on its
  spawn heading and speed; GUIDED must be entered by a command (entering GUIDED,
  like ArduPlane, starts a loiter at the current point until a heading or point
  command arrives). `--vehicles N` spawns on the ground at home, disarmed, in
  MANUAL (ArduPlane's INITIAL_MODE); TAKEOFF mode + arming launches it.
  `--vehicles N --airborne` spawns them flying north, 200 m apart, for tests.
  `--scenario FILE --on-ground` puts the scenario's UAVs on the ground at their
  positions and headings instead, each its own home, as SITL instances booted there.
- Telemetry rates and every scenario time are simulated time; time_boot_ms is
  simulated milliseconds since t = 0. Latency (`--latency`) is real time.
- The trace adds alt_m, speed_mps, mode and armed to DESIGN §5's fields.

`sitl_mock` imports `planner` (for the shared kinematics); it never imports `link`.
"""

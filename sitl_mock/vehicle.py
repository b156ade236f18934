"""The autopilot state machine of one mock ArduPlane, and the fleet's shared physics step.

A `MockVehicle` knows its mode, arming state, guided targets and true state
(local metres, x east / y north, course in radians CCW from east). It does not
speak MAVLink (`protocol.py` does) and it does not integrate itself: `Fleet.step`
asks every airborne vehicle for a course, speed and bank limit
(`MockVehicle.guidance`) and advances all of them at once with one
`planner.kinematics` model, so the mock and the offline simulator fly the same
physics. Altitude, the takeoff roll and the on-ground state are handled here,
at bounded rates (TECS_CLMB_MAX / TECS_SINK_MAX). With the ArduPlane-like model the
ArduPlane personality flies ARDUPLANE_SITL_AIRFRAME: SITL's ground speed over its airspeed
demand and its climb rates (docs/sitl.md); the ideal vehicle flies the demand.

Mode semantics follow ArduPlane:
- GUIDED, LOITER, CIRCLE: loiter at the point where the mode was entered
  (WP_LOITER_RAD; positive radius = clockwise); GUIDED then follows DO_REPOSITION /
  guided waypoints, and MAV_CMD_GUIDED_CHANGE_HEADING overrides the loiter with
  a course to hold (until a new waypoint or a mode change clears it).
- RTL, and AUTO with the (always empty) mission: loiter at the nearest rally point
  (within RALLY_LIMIT_KM, at its altitude; home instead when RALLY_INCL_HOME = 1
  and home is nearer), else at home at RTL_ALTITUDE.
- TAKEOFF: on the ground and armed, roll along the launch heading, climb to
  TKOFF_ALT, then loiter TKOFF_DIST ahead of the launch point.
- MANUAL, STABILIZE, FBWA/FBWB, CRUISE, ...: with no pilot input, wings level on
  the course held when the mode was entered, at the altitude held then.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planner.kinematics import ArduPlaneLike, Batch, IdealDubins
from planner.units import G_MPS2, compass_deg_to_theta, wrap_pi
from sitl_mock.enums import DISARM_FORCE_MAGIC, LandedState, MavResult, PlaneMode
from sitl_mock.params import ParamTable

LOITER_GAIN = 2.0
"""Radial gain of the loiter vector field: course bends toward the circle by atan(k e / r)."""


@dataclass(frozen=True)
class Airframe:
    """What the simulated airframe can do beyond its autopilot's parameters."""

    ground_per_airspeed: float = 1.0
    """Ground speed over the airspeed demand in still air."""
    takeoff_climb_mps: float | None = None
    """Climb rate in TAKEOFF mode; None: TECS_CLMB_MAX, as in any other mode."""
    climb_limit_mps: float | None = None
    """The airframe's best climb at cruise, below TECS_CLMB_MAX; None: no limit."""


ARDUPLANE_SITL_AIRFRAME = Airframe(
    ground_per_airspeed=1.06, takeoff_climb_mps=9.8, climb_limit_mps=3.6
)
"""ArduPlane SITL's plane model, measured (docs/sitl.md):
- ground speed 1.06 times the airspeed demand: ArduPlane's airspeed (AIRSPEED_CRUISE, the
  GUIDED speed command, VFR_HUD.airspeed) is equivalent airspeed, ground speed is true
  airspeed; 24.9 m/s over ground at 23.5 demanded, 26.5 at 25, on every course, no wind,
  584 m AMSL and 40 m up (the standard atmosphere alone would give 1.03 there);
- TAKEOFF climbs at 9.8 m/s (full throttle, pitch up to plane.parm's PTCH_LIM_MAX_DEG 25);
- GUIDED climbs at 3.5-3.6 m/s at 25 m/s with TECS_CLMB_MAX at its default 5: the
  airframe's limit, not the parameter's.
Each in every mission run of docs/sitl.md's fidelity table."""
IDEAL_AIRFRAME = Airframe()
"""The demanded speed, and TECS_CLMB_MAX in every mode (the ideal vehicle, PX4's personality)."""
CAPTURE_RADII = 3.0
"""A guided point further than this many loiter radii away is flown straight at, until it
is first reached (ArduPlane's `Plane::update_loiter`: waypoint navigation while more than
3 x the radius from a point never reached, then the loiter)."""
LOITER_SLACK = 1.15
"""A loiter tighter than the vehicle can fly is flown at this times its tightest circle,
leaving bank for the radial correction."""
GROUND_ACCEL_MPS2 = 3.0
"""Takeoff-roll acceleration, m/s^2 (full throttle on the runway)."""


@dataclass(frozen=True)
class Spawn:
    """Where and how a vehicle starts."""

    uav_id: int
    """The scenario's UAV id (trace and fault ids)."""
    x_m: float
    y_m: float
    heading_deg: float
    """Compass heading, degrees."""
    speed_mps: float
    """Airspeed when airborne; the cruise speed (AIRSPEED_CRUISE) either way."""
    max_bank_deg: float
    """Bank limit (ROLL_LIMIT_DEG)."""
    airborne: bool
    alt_rel_m: float = 100.0
    """Altitude above home when spawned airborne, metres."""


@dataclass
class _Loiter:
    x_m: float
    y_m: float
    radius_m: float
    ccw: bool
    reached: bool = False
    """Came within CAPTURE_RADII radii of the point: loitering from then on."""


class MockVehicle:
    """One ArduPlane-like vehicle: mode, arming, guidance targets and true state."""

    def __init__(
        self, index: int, spawn: Spawn, params: ParamTable, airframe: Airframe = IDEAL_AIRFRAME
    ) -> None:
        self.index = index
        self.airframe = airframe
        self.uav_id = spawn.uav_id
        self.params = params
        self.x_m = spawn.x_m
        self.y_m = spawn.y_m
        self.theta_rad = float(compass_deg_to_theta(spawn.heading_deg))
        self.bank_rad = 0.0
        self.turn_rate_rad_s = 0.0  # course rate of the last physics step, CCW (ATTITUDE)
        self.alt_rel_m = spawn.alt_rel_m if spawn.airborne else 0.0
        self.climb_mps = 0.0
        self.alive = True
        self.on_ground = not spawn.airborne
        self.speed_mps = spawn.speed_mps * airframe.ground_per_airspeed if spawn.airborne else 0.0
        self.armed = spawn.airborne
        self.mode = PlaneMode.CRUISE if spawn.airborne else PlaneMode.MANUAL
        self.home_x_m, self.home_y_m = (0.0, 0.0) if spawn.airborne else (spawn.x_m, spawn.y_m)
        self.hold_course_rad = self.theta_rad
        self.alt_target_rel_m = self.alt_rel_m
        self.alt_rate_mps: float | None = None
        self.loiter: _Loiter | None = None
        self.heading_override_rad: float | None = None
        self.heading_accel_mps2 = 0.0
        self.speed_target_mps: float | None = None
        self.takeoff_start: tuple[float, float, float] | None = None
        """(x, y, course) where the current takeoff began."""
        self.rally_points: Callable[[], list[tuple[float, float, float]]] = list
        """The rally points (x_m, y_m, alt_m) RTL may go to (set by the MAVLink side)."""

    # -- derived state ---------------------------------------------------------------
    @property
    def sysid(self) -> int:
        return self.index + 1

    @property
    def heading_deg(self) -> float:
        """Compass heading in [0, 360), degrees (planner.units convention, scalar fast path)."""
        deg = (90.0 - math.degrees(self.theta_rad)) % 360.0
        return 0.0 if deg >= 360.0 else deg

    @property
    def landed_state(self) -> LandedState:
        if self.on_ground:
            return LandedState.ON_GROUND
        if self.mode == PlaneMode.TAKEOFF and self.takeoff_start is not None:
            return LandedState.TAKEOFF
        return LandedState.IN_AIR

    def bank_limit_rad(self) -> float:
        limit = math.radians(min(max(self.params["ROLL_LIMIT_DEG"], 1.0), 85.0))
        if self.mode == PlaneMode.GUIDED and self.heading_override_rad is not None:
            limit = min(limit, math.atan(self.heading_accel_mps2 / G_MPS2))
        return limit

    def cruise_speed_mps(self) -> float:
        """The airspeed to fly: the guided target, else AIRSPEED_CRUISE (kept to a sane range)."""
        if self.mode == PlaneMode.GUIDED and self.speed_target_mps is not None:
            speed = self.speed_target_mps
        else:
            speed = float(self.params["AIRSPEED_CRUISE"])
        return min(max(speed, 3.0), 100.0)

    def true_speed_target_mps(self) -> float:
        """The speed over ground that the airspeed demand flies at (still air)."""
        return self.cruise_speed_mps() * self.airframe.ground_per_airspeed

    @property
    def airspeed_mps(self) -> float:
        """What the airspeed sensor reads (VFR_HUD): the ground speed over ground_per_airspeed."""
        return self.speed_mps / self.airframe.ground_per_airspeed

    def loiter_radius_m(self) -> tuple[float, bool]:
        """WP_LOITER_RAD as (radius, counter-clockwise): a negative value loiters CCW."""
        r = float(self.params["WP_LOITER_RAD"])
        return max(abs(r), 1.0), r < 0

    # -- commands ----------------------------------------------------------------------
    def set_mode(self, mode: PlaneMode) -> None:
        """Enter `mode` with ArduPlane's entry behaviour (see the module docstring)."""
        self.mode = mode
        self.heading_override_rad = None
        self.speed_target_mps = None
        self.alt_rate_mps = None
        self.hold_course_rad = self.theta_rad
        radius, ccw = self.loiter_radius_m()
        if mode in (PlaneMode.GUIDED, PlaneMode.LOITER, PlaneMode.CIRCLE):
            self.loiter = _Loiter(self.x_m, self.y_m, radius, ccw)
            self.alt_target_rel_m = self.alt_rel_m
        elif mode in (PlaneMode.RTL, PlaneMode.AUTO):
            rtl_r = float(self.params["RTL_RADIUS"])
            if rtl_r != 0.0:
                radius, ccw = abs(rtl_r), rtl_r < 0
            x, y, alt = self.rtl_destination()
            self.loiter = _Loiter(x, y, radius, ccw)
            self.alt_target_rel_m = alt
        elif mode == PlaneMode.TAKEOFF:
            self.loiter = None
            if not self.on_ground:
                self._takeoff_loiter(self.x_m, self.y_m, self.theta_rad)
                self.alt_target_rel_m = max(self.alt_rel_m, float(self.params["TKOFF_ALT"]))
        else:
            self.loiter = None
            self.alt_target_rel_m = self.alt_rel_m
        if not self.on_ground:
            self.takeoff_start = None

    def rtl_destination(self) -> tuple[float, float, float]:
        """Where RTL goes: AP_Rally's `calc_best_rally_or_home_location`, flat ground."""
        home = (self.home_x_m, self.home_y_m, float(self.params["RTL_ALTITUDE"]))
        points = self.rally_points()
        if not points:
            return home
        best = min(points, key=lambda p: math.hypot(p[0] - self.x_m, p[1] - self.y_m))
        d = math.hypot(best[0] - self.x_m, best[1] - self.y_m)
        limit_m = float(self.params["RALLY_LIMIT_KM"]) * 1000.0
        if limit_m > 0 and d > limit_m:
            return home
        d_home = math.hypot(home[0] - self.x_m, home[1] - self.y_m)
        if int(self.params["RALLY_INCL_HOME"]) == 1 and d_home < d:
            return home
        return best

    def arm(self, arm: bool, force_code: float) -> MavResult:
        """COMPONENT_ARM_DISARM: ArduPlane refuses to disarm in flight unless forced."""
        if arm:
            self.armed = True
            if self.on_ground:
                self.home_x_m, self.home_y_m = self.x_m, self.y_m
            return MavResult.ACCEPTED
        if not self.armed:
            return MavResult.ACCEPTED
        if not self.on_ground and int(force_code) != DISARM_FORCE_MAGIC:
            return MavResult.FAILED
        self.armed = False
        return MavResult.ACCEPTED

    def change_heading(self, course_deg: float, accel_mps2: float) -> None:
        self.heading_override_rad = float(compass_deg_to_theta(course_deg))
        self.heading_accel_mps2 = max(accel_mps2, 0.05)

    def clear_heading(self) -> None:
        self.heading_override_rad = None

    def guided_point(
        self, x_m: float, y_m: float, alt_rel_m: float, radius_m: float | None, ccw: bool | None
    ) -> None:
        """A guided waypoint (DO_REPOSITION or MISSION_ITEM_INT current=2): fly there, loiter."""
        default_r, default_ccw = self.loiter_radius_m()
        self.heading_override_rad = None
        self.loiter = _Loiter(
            x_m,
            y_m,
            radius_m if radius_m is not None and radius_m > 0 else default_r,
            default_ccw if ccw is None else ccw,
        )
        self.alt_target_rel_m = alt_rel_m

    def change_altitude(self, alt_rel_m: float, rate_mps: float | None) -> None:
        self.alt_target_rel_m = alt_rel_m
        self.alt_rate_mps = rate_mps

    # -- guidance ------------------------------------------------------------------------
    def _takeoff_loiter(self, x_m: float, y_m: float, course_rad: float) -> None:
        dist = min(max(float(self.params["TKOFF_DIST"]), 0.0), 10_000.0)
        radius, ccw = self.loiter_radius_m()
        self.loiter = _Loiter(
            x_m + dist * math.cos(course_rad), y_m + dist * math.sin(course_rad), radius, ccw
        )

    def guidance(self, lead_s: float, model: IdealDubins | ArduPlaneLike) -> tuple[float, float]:
        """(course command, speed command) for the next physics step.

        `lead_s` is the model's course-loop time constant: the loiter's turn-rate
        feed-forward is added as a course lead of omega * lead_s, so that both
        models settle on the requested radius. A loiter tighter than the smallest circle
        `model` can fly at this speed and bank limit is flown at LOITER_SLACK times that
        circle, so that it settles on a steady circle.
        """
        speed = self.true_speed_target_mps()
        if self.mode == PlaneMode.GUIDED and self.heading_override_rad is not None:
            return self.heading_override_rad, speed
        lo = self.loiter
        if lo is not None and not (
            self.mode == PlaneMode.TAKEOFF and self.alt_rel_m < self.alt_target_rel_m - 2.0
        ):
            dx, dy = lo.x_m - self.x_m, lo.y_m - self.y_m
            if not lo.reached and math.hypot(dx, dy) > CAPTURE_RADII * lo.radius_m:
                return math.atan2(dy, dx), speed
            lo.reached = True
            speed_now = max(self.speed_mps, 1.0)
            course, omega_ff = loiter_course(
                self.x_m,
                self.y_m,
                lo.x_m,
                lo.y_m,
                max(lo.radius_m, LOITER_SLACK * model.steady_turn_radius_m(speed_now)),
                lo.ccw,
                speed_now,
            )
            return course + omega_ff * lead_s, speed
        return self.hold_course_rad, speed

    def vertical_step(self, dt_s: float) -> None:
        """Altitude toward its target at the climb/sink limits (or the commanded rate)."""
        if self.on_ground:
            self.climb_mps = 0.0
            return
        target = self.alt_target_rel_m if self.armed else -1.0
        climb_max = max(float(self.params["TECS_CLMB_MAX"]), 0.1)
        sink_max = max(float(self.params["TECS_SINK_MAX"]), 0.1)
        af = self.airframe
        if self.mode == PlaneMode.TAKEOFF and af.takeoff_climb_mps is not None:
            climb_max = af.takeoff_climb_mps
        elif af.climb_limit_mps is not None:
            climb_max = min(climb_max, af.climb_limit_mps)
        if self.alt_rate_mps is not None:
            climb_max = min(climb_max, self.alt_rate_mps)
            sink_max = min(sink_max, self.alt_rate_mps)
        err = target - self.alt_rel_m
        # First-order approach (time constant 2 s) bounded by the climb/sink limits.
        rate = min(max(err / 2.0, -sink_max), climb_max)
        self.climb_mps = rate
        self.alt_rel_m += rate * dt_s
        if self.alt_rel_m <= 0.0 and not self.armed:
            self.alt_rel_m, self.on_ground, self.speed_mps, self.bank_rad = 0.0, True, 0.0, 0.0
            self.turn_rate_rad_s = 0.0

    def ground_step(self, dt_s: float) -> None:
        """On the ground: sit still, or roll for takeoff when armed in TAKEOFF mode."""
        if not (self.armed and self.mode == PlaneMode.TAKEOFF):
            self.speed_mps = 0.0
            return
        if self.takeoff_start is None:
            self.takeoff_start = (self.x_m, self.y_m, self.theta_rad)
            self.hold_course_rad = self.theta_rad
        top = self.true_speed_target_mps()
        self.speed_mps = min(self.speed_mps + GROUND_ACCEL_MPS2 * dt_s, top)
        self.x_m += self.speed_mps * math.cos(self.theta_rad) * dt_s
        self.y_m += self.speed_mps * math.sin(self.theta_rad) * dt_s
        rotate_mps = min(float(self.params["AIRSPEED_MIN"]) + 2.0, self.cruise_speed_mps())
        if self.airspeed_mps >= rotate_mps:
            self.on_ground = False
            x0, y0, c0 = self.takeoff_start
            self._takeoff_loiter(x0, y0, c0)
            self.alt_target_rel_m = float(self.params["TKOFF_ALT"])

    def finish_takeoff_if_done(self) -> None:
        if (
            self.mode == PlaneMode.TAKEOFF
            and self.takeoff_start is not None
            and not self.on_ground
            and self.alt_rel_m >= self.alt_target_rel_m - 2.0
        ):
            self.takeoff_start = None


def loiter_course(
    x_m: float,
    y_m: float,
    cx_m: float,
    cy_m: float,
    radius_m: float,
    ccw: bool,
    speed_mps: float,
) -> tuple[float, float]:
    """Vector-field loiter guidance: (course to fly, feed-forward turn rate rad/s).

    On the circle the course is the tangent; off it the course bends toward the
    circle by atan(k (d - r) / r), so from far away it points at the centre.
    The feed-forward V / r fades out away from the circle.
    """
    dx, dy = x_m - cx_m, y_m - cy_m
    d = math.hypot(dx, dy)
    phi = math.atan2(dy, dx)
    sign = 1.0 if ccw else -1.0
    course = phi + sign * (math.pi / 2.0 + math.atan(LOITER_GAIN * (d - radius_m) / radius_m))
    fade = min(max(1.0 - abs(d - radius_m) / radius_m, 0.0), 1.0)
    return float(wrap_pi(course)), sign * speed_mps / radius_m * fade


Model = IdealDubins | ArduPlaneLike


class Fleet:
    """All vehicles of one process, advanced together by one physics step of simulated time."""

    def __init__(self, vehicles: list[MockVehicle], ideal: bool, dt_s: float) -> None:
        self.vehicles = vehicles
        self.ideal = ideal
        self.dt_s = dt_s
        self.t_s = 0.0
        self._models: dict[float, Model] = {}

    def _model(self, bank_rad: float) -> Model:
        key = round(bank_rad, 6)
        model = self._models.get(key)
        if model is None:
            model = IdealDubins(key) if self.ideal else ArduPlaneLike(key)
            self._models[key] = model
        return model

    def _lead_s(self, model: Model) -> float:
        if isinstance(model, ArduPlaneLike):
            return model.course_time_constant_s
        return self.dt_s

    def step(self) -> None:
        """Advance every live vehicle by dt_s of simulated time."""
        dt = self.dt_s
        groups: dict[float, list[MockVehicle]] = {}
        for v in self.vehicles:
            if not v.alive:
                continue
            if v.on_ground:
                v.ground_step(dt)
                continue
            groups.setdefault(round(v.bank_limit_rad(), 6), []).append(v)
        for bank, members in groups.items():
            model = self._model(bank)
            lead = self._lead_s(model)
            cmds = [v.guidance(lead, model) for v in members]
            batch = Batch(
                np.array([v.x_m for v in members]),
                np.array([v.y_m for v in members]),
                np.array([v.theta_rad for v in members]),
                np.array([v.speed_mps for v in members]),
                np.clip(np.array([v.bank_rad for v in members]), -bank, bank),
            )
            out = model.step_arrays(
                batch, np.array([c[0] for c in cmds]), np.array([c[1] for c in cmds]), dt
            )
            for i, v in enumerate(members):
                v.x_m = float(out.x_m[i])
                v.y_m = float(out.y_m[i])
                v.turn_rate_rad_s = float(wrap_pi(float(out.theta_rad[i]) - v.theta_rad)) / dt
                v.theta_rad = float(out.theta_rad[i])
                v.speed_mps = float(out.speed_mps[i])
                v.bank_rad = float(out.bank_rad[i])
                v.vertical_step(dt)
                v.finish_takeoff_if_done()
        self.t_s += dt

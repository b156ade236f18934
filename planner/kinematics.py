"""Vehicle motion models shared by the offline simulator and `sitl_mock`.

Two models fly the same interface, `model.step(state, command, dt_s) -> state`:

- `IdealDubins`: the paper's vehicle (eqs 9-13). Constant speed, turn rate
  bounded by V / R_min, and it turns at the bound until the commanded course is
  reached, with no roll-in and no overshoot.
- `ArduPlaneLike`: what ArduPlane SITL does with a GUIDED course command
  (MAV_CMD_GUIDED_CHANGE_HEADING), fitted to its measured response. ArduPlane's
  heading loop asks for a bank proportional to the course error (its GUIDED_P,
  5000 centidegrees per radian, limited by the bank limit); the bank follows in
  a fifth of a second; and SITL's airframe turns at only 0.74 of the coordinated
  rate g tan(bank) / V for that bank. There is no dead time: SITL banks within
  0.5 s of the command. The slow part of a 90 degree change is the exponential
  tail once the error is below the saturation (a time constant of
  V / (0.74 g 0.87), 3.9 s at 25 m/s). docs/sitl.md has the measurements.

Both are batched: `step_arrays` advances many vehicles at once with numpy, and
the dataclass `step` is a scalar convenience around it. Angles are radians in
the maths convention (planner.units).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from planner.units import G_MPS2

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class AirState:
    """The horizontal state of one fixed-wing vehicle."""

    x_m: float
    """East position, metres."""
    y_m: float
    """North position, metres."""
    theta_rad: float
    """Course over ground, radians CCW from east (maths convention)."""
    speed_mps: float
    """Ground speed, m/s (no wind: equal to airspeed)."""
    bank_rad: float = 0.0
    """Bank angle, radians, positive = turning left (CCW)."""


@dataclass(frozen=True)
class Command:
    """What guidance asks of a vehicle for the next step."""

    course_rad: float
    """Commanded course, radians CCW from east."""
    speed_mps: float | None = None
    """Commanded speed, m/s; None keeps the current speed."""


@dataclass(frozen=True)
class Batch:
    """Many vehicles' states as parallel float64 arrays (all the same shape)."""

    x_m: F64
    y_m: F64
    theta_rad: F64
    speed_mps: F64
    bank_rad: F64

    @staticmethod
    def of(states: list[AirState]) -> Batch:
        def col(name: str) -> F64:
            return np.array([getattr(s, name) for s in states], dtype=np.float64)

        return Batch(col("x_m"), col("y_m"), col("theta_rad"), col("speed_mps"), col("bank_rad"))

    def states(self) -> list[AirState]:
        return [
            AirState(float(x), float(y), float(t), float(v), float(b))
            for x, y, t, v, b in zip(
                self.x_m, self.y_m, self.theta_rad, self.speed_mps, self.bank_rad, strict=True
            )
        ]


class VehicleModel(Protocol):
    """Anything that can advance a batch of vehicles by dt seconds."""

    @property
    def max_bank_rad(self) -> float: ...

    def step_arrays(
        self, batch: Batch, course_cmd_rad: F64, speed_cmd_mps: F64, dt_s: float
    ) -> Batch: ...


_uclip: Callable[..., F64] = getattr(getattr(np, "_core", np), "umath", np).clip
"""numpy's clip ufunc itself (what np.clip calls after its Python-level dispatch)."""

_TWO_PI = 2.0 * np.pi
_G_TAN: dict[float, np.float64] = {}
"""max_bank_rad -> G_MPS2 * tan(max_bank_rad), the numerator of the turn-rate bound."""


def _wrap(a: F64) -> F64:
    """planner.units.wrap_pi for a float64 array, without its conversions (same operations)."""
    out: F64 = (a + np.pi) % _TWO_PI - np.pi
    return out


def _g_tan(max_bank_rad: float) -> np.float64:
    g = _G_TAN.get(max_bank_rad)
    if g is None or max_bank_rad == 0.0:  # 0.0 and -0.0 share a key but not a tangent
        g = G_MPS2 * np.tan(max_bank_rad)
        _G_TAN[max_bank_rad] = g
    return g


def _advance_arc(
    x: F64, y: F64, theta: F64, speed: F64, omega: F64, dt_s: float
) -> tuple[F64, F64, F64]:
    """Exact integration of eqs 9-11 over dt for a constant turn rate omega (rad/s).

    Written for speed on small batches (it runs every physics step): each sine and
    cosine is taken once and the straight-flight branch is only evaluated when some
    vehicle flies straight; the operations per element are the plain formulas'.
    """
    theta1 = theta + omega * dt_s
    small = np.abs(omega) < 1e-9
    sin0, cos0 = np.sin(theta), np.cos(theta)
    if small.any():
        safe = np.where(small, 1.0, omega)
        v_w = speed / safe
        dx = np.where(small, speed * cos0 * dt_s, v_w * (np.sin(theta1) - sin0))
        # -(speed / w) is -speed / w bit for bit (IEEE negation is exact).
        dy = np.where(small, speed * sin0 * dt_s, np.negative(v_w) * (np.cos(theta1) - cos0))
    else:
        v_w = speed / omega
        dx = v_w * (np.sin(theta1) - sin0)
        dy = np.negative(v_w) * (np.cos(theta1) - cos0)
    return x + dx, y + dy, _wrap(theta1)


def _approach_speed(speed: F64, speed_cmd: F64, accel_mps2: float, dt_s: float) -> F64:
    return speed + _uclip(speed_cmd - speed, -accel_mps2 * dt_s, accel_mps2 * dt_s)


@dataclass(frozen=True)
class IdealDubins:
    """The paper's Dubins vehicle: |omega| <= V / R_min = g tan(max_bank) / V (eqs 12-13)."""

    max_bank_rad: float
    """Bank limit, radians; sets R_min."""
    accel_mps2: float = 1.0
    """Speed change rate when the commanded speed differs, m/s^2."""

    def steady_turn_radius_m(self, speed_mps: float) -> float:
        """The tightest circle flown at `speed_mps`: V^2 / (g tan(max_bank))."""
        return speed_mps**2 / (G_MPS2 * math.tan(self.max_bank_rad))

    def step_arrays(
        self, batch: Batch, course_cmd_rad: F64, speed_cmd_mps: F64, dt_s: float
    ) -> Batch:
        if batch.x_m.ndim == 1 and batch.x_m.size <= SMALL_BATCH:
            return _ideal_small(self, batch, course_cmd_rad, speed_cmd_mps, dt_s)
        speed = _approach_speed(batch.speed_mps, speed_cmd_mps, self.accel_mps2, dt_s)
        omega_max = _g_tan(self.max_bank_rad) / np.maximum(speed, 1e-6)
        err = _wrap(course_cmd_rad - batch.theta_rad)
        # Turn at the bound, but never past the commanded course within this step.
        omega = _uclip(err / dt_s, -omega_max, omega_max)
        x, y, theta = _advance_arc(batch.x_m, batch.y_m, batch.theta_rad, speed, omega, dt_s)
        bank = np.arctan(omega * speed / G_MPS2)
        return Batch(x, y, theta, speed, bank)

    def step(self, state: AirState, command: Command, dt_s: float) -> AirState:
        return _step_one(self, state, command, dt_s)


SMALL_BATCH = 8
"""Up to this many vehicles `IdealDubins` steps in plain floats (numpy's per-call cost
dominates at a handful of vehicles); the sines, cosines and arctangents stay numpy's."""


def _ideal_small(
    m: IdealDubins, batch: Batch, course_cmd_rad: F64, speed_cmd_mps: F64, dt_s: float
) -> Batch:
    """`IdealDubins.step_arrays` element by element in plain floats, bit for bit the same.

    Python's float + - * / % abs and comparisons are the IEEE operations numpy's
    float64 ufuncs apply (Python's % is numpy's remainder: fmod, then the divisor's
    sign); clip and maximum are spelled out with numpy's NaN rules; the
    transcendental functions are numpy's own, called on the whole batch.
    """
    pi, two_pi = math.pi, _TWO_PI
    lim, nlim = m.accel_mps2 * dt_s, -m.accel_mps2 * dt_s
    g_tan = float(_g_tan(m.max_bank_rad))
    shape = batch.theta_rad.shape
    th = batch.theta_rad.tolist()
    cmd, spd = (
        a.tolist() if a.shape == shape else np.broadcast_to(a, len(th)).tolist()
        for a in (np.asarray(course_cmd_rad), np.asarray(speed_cmd_mps))
    )
    speed, omega, theta1 = [], [], []
    for sp, c, sc, t in zip(batch.speed_mps.tolist(), cmd, spd, th, strict=True):
        # numpy's clip of one float64 (its _NPY_CLIP: NaN kept), for the speed change
        # and below for the turn rate.
        d = sc - sp
        if d == d:
            d = d if d > nlim else nlim
            d = d if d < lim else lim
        sp = sp + d
        v = sp if (sp >= 1e-6 or sp != sp) else 1e-6  # np.maximum(speed, 1e-6)
        w_max = g_tan / v
        w = ((c - t + pi) % two_pi - pi) / dt_s
        if w == w:
            nw = -w_max
            w = w if w > nw else nw
            w = w if w < w_max else w_max
        speed.append(sp)
        omega.append(w)
        theta1.append(t + w * dt_s)
    th1_a = np.array(theta1)
    sin0, cos0 = np.sin(batch.theta_rad).tolist(), np.cos(batch.theta_rad).tolist()
    sin1, cos1 = np.sin(th1_a).tolist(), np.cos(th1_a).tolist()
    xs = batch.x_m.tolist()
    ys = batch.y_m.tolist()
    ts, bank_arg = [], []
    for i in range(len(th)):
        sp, w, t1 = speed[i], omega[i], theta1[i]
        if abs(w) < 1e-9:
            xs[i] += sp * cos0[i] * dt_s
            ys[i] += sp * sin0[i] * dt_s
        else:
            v_w = sp / w
            xs[i] += v_w * (sin1[i] - sin0[i])
            ys[i] += -v_w * (cos1[i] - cos0[i])
        ts.append((t1 + pi) % two_pi - pi)
        bank_arg.append(w * sp / G_MPS2)
    return Batch(
        np.array(xs), np.array(ys), np.array(ts), np.array(speed), np.arctan(np.array(bank_arg))
    )


GUIDED_HEADING_GAIN = math.radians(50.0)
"""ArduPlane's guided heading loop: bank demanded per radian of course error (the default
GUIDED_P of 5000 centidegrees per radian, ArduPlane's Parameters.h)."""
SITL_TURN_EFFICIENCY = 0.74
"""Course rate over the coordinated rate g tan(bank) / V, measured on ArduPlane SITL's plane
model: 8.9 deg/s at 30 deg of bank and 5.7 deg/s at 20 deg, at 26.6 m/s over ground."""
NOMINAL_SPEED_MPS = 25.0
"""The cruise speed at which `ArduPlaneLike.course_time_constant_s` is quoted."""


@dataclass(frozen=True)
class ArduPlaneLike:
    """ArduPlane SITL's response to a course command: P heading loop, quick bank, slow turn.

    Fitted to ArduPlane SITL (V4.7.0-dev) in GUIDED with MAV_CMD_GUIDED_CHANGE_HEADING,
    on the vehicle clock: the time to within 5 deg of a 90 deg change and the advance and
    transfer of that turn agree within 0.1 s and 6 m at 20 and 30 deg of bank, within 3 m
    at 45 deg, and a course ramp of 5 deg/s is followed 20 deg behind (SITL: 22 deg).
    """

    max_bank_rad: float
    """Bank limit (ROLL_LIMIT_DEG, or the command's lateral-acceleration limit), radians."""
    course_gain: float = GUIDED_HEADING_GAIN
    """Bank demanded per radian of course error, before the bank limit."""
    turn_efficiency: float = SITL_TURN_EFFICIENCY
    """Turn rate = this x g tan(bank) / V."""
    roll_tau_s: float = 0.2
    """First-order time constant of the bank response, seconds."""
    roll_rate_max_rad_s: float = float(np.radians(60.0))
    """Roll-rate limit, rad/s."""
    accel_mps2: float = 1.0
    """Speed change rate, m/s^2."""
    substep_s: float = 0.02
    """Internal integration step, seconds (the bank dynamics need it finer than 0.1 s)."""

    @property
    def course_time_constant_s(self) -> float:
        """Small-error course response time at `NOMINAL_SPEED_MPS`: V / (efficiency g gain).

        The path followers lead the vehicle by this much (planner.guidance).
        """
        return NOMINAL_SPEED_MPS / (self.turn_efficiency * G_MPS2 * self.course_gain)

    def steady_turn_radius_m(self, speed_mps: float) -> float:
        """The tightest circle flown at `speed_mps`: V^2 / (efficiency g tan(max_bank))."""
        return speed_mps**2 / (self.turn_efficiency * G_MPS2 * math.tan(self.max_bank_rad))

    def step_arrays(
        self, batch: Batch, course_cmd_rad: F64, speed_cmd_mps: F64, dt_s: float
    ) -> Batch:
        n_sub = max(1, int(np.ceil(dt_s / self.substep_s - 1e-9)))
        h = dt_s / n_sub
        x, y, theta, bank = batch.x_m, batch.y_m, batch.theta_rad, batch.bank_rad
        speed = batch.speed_mps
        turn_g = self.turn_efficiency * G_MPS2
        for _ in range(n_sub):
            speed = _approach_speed(speed, speed_cmd_mps, self.accel_mps2, h)
            v = np.maximum(speed, 1e-6)
            err = _wrap(course_cmd_rad - theta)
            bank_cmd = _uclip(self.course_gain * err, -self.max_bank_rad, self.max_bank_rad)
            rate = _uclip(
                (bank_cmd - bank) / self.roll_tau_s,
                -self.roll_rate_max_rad_s,
                self.roll_rate_max_rad_s,
            )
            bank = _uclip(bank + rate * h, -self.max_bank_rad, self.max_bank_rad)
            omega = turn_g * np.tan(bank) / v
            x, y, theta = _advance_arc(x, y, theta, speed, omega, h)
        return Batch(x, y, theta, speed, bank)

    def step(self, state: AirState, command: Command, dt_s: float) -> AirState:
        return _step_one(self, state, command, dt_s)


COURSE_RESPONSE_S = ArduPlaneLike(max_bank_rad=0.0).course_time_constant_s
"""ArduPlane's small-error course time constant at the nominal speed, 3.9 s."""


def _step_one(model: VehicleModel, state: AirState, command: Command, dt_s: float) -> AirState:
    speed_cmd = state.speed_mps if command.speed_mps is None else command.speed_mps
    out = model.step_arrays(
        Batch.of([state]),
        np.array([command.course_rad]),
        np.array([speed_cmd]),
        dt_s,
    ).states()[0]
    return out


def make_model(name: str, max_bank_rad: float) -> IdealDubins | ArduPlaneLike:
    """Build a model by its CLI name: 'ideal' or 'arduplane'."""
    if name == "ideal":
        return IdealDubins(max_bank_rad=max_bank_rad)
    if name == "arduplane":
        return ArduPlaneLike(max_bank_rad=max_bank_rad)
    raise ValueError(f"unknown vehicle model {name!r}: use 'ideal' or 'arduplane'")

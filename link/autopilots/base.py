"""The autopilot-strategy interface: what the GCS service asks of any autopilot family.

The service never sends MAVLink itself; it holds one `AutopilotStrategy` per
vehicle and calls:

    async with make_strategy(vehicle_config, vehicle) as ap:   # link.autopilots
        report = await ap.start()          # any state -> guided flight; StartupReport
        radius = ap.planner_turn_radius_m  # R_min to plan this vehicle with
        ap.request(Guidance(course_deg=87.0, lookahead_xy_m=(1200.0, 900.0)))
        ...                                # (non-blocking, latest request wins)
        await ap.shutdown()                # LOITER or RTL per config
        await ap.restore_settings()        # the autopilot's parameters as they were

`request()` is what a planning loop should use: it never blocks, and a
background task sends only the newest guidance (a slow or lossy link coalesces
requests instead of queueing stale ones). `guide()` is the awaitable form.

Entering the strategy's context starts its supervision task: if the vehicle
leaves the guided mode after `start()` (an operator's mode change, a
failsafe), the strategy re-enters it and re-applies speed, altitude and the
last course, or, when configured to yield (`yield_on_mode_change`), stops
commanding that vehicle (`in_control` becomes False). Both are logged.

Safety settings: before `start()` the service may hand the strategy a
`link.safety.SafetyPlan` (`configure_safety`); `start()` then gives the
autopilot the zones as its fence and sets its GCS failsafe, and
`settings_changes` lists every parameter changed with its previous value (for
the mission record). `restore_settings()` writes those values back; it is
called at every clean end and never raises for a link failure.
`guided_by_us` becomes True the moment the strategy commands its vehicle into
the guided mode (before the ACK: a lost ACK may hide an accepted mode change);
from then on the service owes that vehicle a `shutdown()` on every exit path.

A second family (PX4 offboard or guided course via MAVSDK or raw MAVLink) is a
new subclass registered in `link.autopilots.STRATEGIES`; the service does not
change.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Any, ClassVar, Self

from link.config import GuidanceMode, VehicleConfig
from link.errors import LinkError, StartupError
from link.safety import SafetyPlan, SettingChange
from link.tasks import TaskScope
from link.turning import CALIBRATION_CLEARANCE_M, TurnMeasurement, calibration_side
from link.vehicle import Vehicle, VehicleState
from planner.geometry.loiter import LoiterCircle

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Guidance:
    """One guidance request from the planner for one vehicle."""

    course_deg: float
    """Commanded course over ground, compass degrees."""
    lookahead_xy_m: tuple[float, float] | None = None
    """A point on the planned path `lookahead_s` ahead (local metres), for reposition guidance."""


@dataclass(frozen=True)
class StartupStep:
    """One line of a startup transcript."""

    step: str
    """What was done or reached, e.g. `arm`, `takeoff-climb`, `guided`."""
    vehicle_time_s: float
    """The vehicle's clock when the step completed, seconds since its boot."""
    host_elapsed_s: float
    """Host seconds since start() began."""
    mode: int | None
    mode_name: str
    armed: bool
    alt_m: float
    """Altitude above home, metres."""
    airspeed_mps: float
    detail: str = ""


@dataclass(frozen=True)
class StartupReport:
    """What start() did, step by step, and the turn radius it settled on."""

    system_id: int
    steps: tuple[StartupStep, ...]
    turn: TurnMeasurement | None
    """The calibration turn, if one was flown and completed."""
    planner_turn_radius_m: float
    ideal_turn_radius_m: float

    def transcript(self) -> str:
        """The steps as aligned text lines (for notes and logs)."""
        lines = [
            f"vehicle {self.system_id} startup:",
            f"{'step':<18} {'t_vehicle_s':>11} {'t_host_s':>8} {'mode':<9} {'armed':<5} "
            f"{'alt_m':>7} {'airspeed':>8}  detail",
        ]
        for s in self.steps:
            lines.append(
                f"{s.step:<18} {s.vehicle_time_s:>11.1f} {s.host_elapsed_s:>8.2f} "
                f"{s.mode_name:<9} {s.armed!s:<5} {s.alt_m:>7.1f} "
                f"{s.airspeed_mps:>8.1f}  {s.detail}"
            )
        lines.append(
            f"planner turn radius {self.planner_turn_radius_m:.0f} m "
            f"(ideal V^2/(g tan bank) {self.ideal_turn_radius_m:.0f} m)"
        )
        return "\n".join(lines)


class AutopilotStrategy(ABC):
    """Brings one vehicle into guided flight, steers it, supervises it, lets it go."""

    name: ClassVar[str]
    """The `vehicles[].autopilot` value this strategy serves."""

    def __init__(self, config: VehicleConfig, vehicle: Vehicle) -> None:
        self.config = config
        self.vehicle = vehicle
        self.measured_turn: TurnMeasurement | None = None
        self.in_control = True
        """False once the strategy has yielded the vehicle to someone else."""
        self.guided_by_us = False
        """True once this strategy has commanded the guided mode (a shutdown is owed)."""
        self.last_guidance: Guidance | None = None
        self._scope = TaskScope()
        self._pending: Guidance | None = None
        self._wake = asyncio.Event()
        self._guiding = True
        self.safety_plan: SafetyPlan | None = None
        """Fence and failsafe to set at start-up (None: leave the autopilot's alone)."""
        self.hold_point: Callable[[], tuple[float, float] | None] | None = None
        """Where the vehicle should circle now, zone-clear (set by the service; None:
        no zones known). Start-up takes a vehicle found flying into such a hold before
        its slow steps, so it does not fly on in its own mode meanwhile."""
        self._steps: list[StartupStep] = []
        """The start-up transcript so far (`_record`)."""
        self._t0 = time.monotonic()

    def mode_label(self, mode: int | None) -> str:
        """The autopilot's name for a mode number, for the start-up transcript."""
        return str(mode)

    def _record(self, step: str, detail: str = "") -> None:
        """One start-up step into the transcript (and the log), with the vehicle's state."""
        s = self.vehicle.state
        entry = StartupStep(
            step=step,
            vehicle_time_s=self.vehicle.vehicle_time_s(),
            host_elapsed_s=time.monotonic() - self._t0,
            mode=s.mode,
            mode_name=self.mode_label(s.mode),
            armed=s.armed,
            alt_m=s.alt_m,
            airspeed_mps=s.airspeed_mps,
            detail=detail,
        )
        self._steps.append(entry)
        log.info(
            "vehicle %d startup: %s (t=%.1f s, mode %s, armed %s, alt %.1f m) %s",
            self.vehicle.system_id,
            step,
            entry.vehicle_time_s,
            entry.mode_name,
            entry.armed,
            entry.alt_m,
            detail,
        )

    async def _wait(self, step: str, pred: Any, vehicle_budget_s: float) -> VehicleState:
        """Wait for `pred(state)`, at most `vehicle_budget_s` on the vehicle clock."""
        v = self.vehicle
        start_vt = v.vehicle_time_s()

        def check(s: VehicleState) -> bool:
            if pred(s):
                return True
            vt = v.vehicle_time_s()
            if not math.isnan(start_vt) and vt - start_vt > vehicle_budget_s:
                raise StartupError(v.system_id, step, f"not reached within {vehicle_budget_s:g} s")
            return False

        host_budget = vehicle_budget_s / max(min(v.clock_rate, 1000.0), 1e-3) * 2.0 + 10.0
        try:
            return await v.wait_until(check, host_budget)
        except TimeoutError as exc:
            raise StartupError(v.system_id, step, "timed out (vehicle silent?)") from exc

    async def _hold_clear(self, step: str) -> None:
        """Circle `hold_point` (a guided reposition); logged, never raises LinkError."""
        point = None if self.hold_point is None else self.hold_point()
        if point is None:
            self._record(step, "no zone-clear point known: circling where it is")
            return
        try:
            await self.command_point(*point)
        except LinkError as exc:
            log.warning("vehicle %d: hold refused: %s", self.vehicle.system_id, exc)
            self._record(step, f"refused: {exc}")
        else:
            self._record(step, f"circling ({point[0]:.0f}, {point[1]:.0f})")

    def _calibration_course(self, s0: VehicleState, turn_deg: float) -> float | None:
        """The course to command for a `turn_deg` calibration turn from `s0`: to the right,
        else to the left, whichever keeps clear of the zones (`link.turning.
        calibration_side`, at the radius planned before the turn). None, recorded in the
        transcript, where neither does: the planner then keeps the predicted radius."""
        plan = self.safety_plan
        zones = () if plan is None else plan.zones_xyr
        clearance = CALIBRATION_CLEARANCE_M
        if plan is not None:
            clearance = max(clearance, plan.fence.margin_m)
        side = calibration_side(
            s0.x_m, s0.y_m, s0.course_deg, self.planner_turn_radius_m, zones, clearance
        )
        if side is None:
            self._record(
                "calibration-skipped",
                f"a {turn_deg:g} deg turn either way would come within {clearance:g} m of a zone",
            )
            return None
        if side < 0:
            log.info("vehicle %d: calibration turn to the left, clear of the zones",
                     self.vehicle.system_id)  # fmt: skip
        return (s0.course_deg + side * turn_deg) % 360.0

    def configure_safety(self, plan: SafetyPlan) -> None:
        """Give the autopilot these zones and failsafe when `start()` runs."""
        self.safety_plan = plan

    @property
    def settings_changes(self) -> tuple[SettingChange, ...]:
        """Every autopilot parameter start-up changed, with its previous value."""
        return ()

    @property
    def measured_turn_radius_m(self) -> float | None:
        """Effective radius measured by the calibration turn (None if not flown)."""
        return None if self.measured_turn is None else self.measured_turn.effective_radius_m

    @property
    def planner_turn_radius_m(self) -> float:
        """The R_min the planner should use for this vehicle (see link.config)."""
        return self.config.planner_turn_radius_m(self.measured_turn_radius_m)

    async def __aenter__(self) -> Self:
        await self._scope.__aenter__()
        self._scope.start(self._steer_loop(), name=f"steer-{self.vehicle.system_id}")
        self._scope.start(self.supervise(), name=f"supervise-{self.vehicle.system_id}")
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self._scope.__aexit__(exc_type, exc, tb)

    def request(self, guidance: Guidance) -> None:
        """Queue guidance without waiting; only the newest pending request is sent."""
        if not self._guiding:
            return
        self._pending = guidance
        self._wake.set()

    def hold_guidance(self) -> None:
        """Send no more guidance: drop what is pending, abandon a send awaiting its ACK.

        The service calls it before `shutdown()`, so no resent course command can land
        after the exit command and override it.
        """
        self._guiding = False
        self._pending = None
        self._wake.set()  # supersedes a guidance send still waiting for its ACK

    async def guide(self, guidance: Guidance) -> None:
        """Send one guidance request now, by the configured method."""
        if not (self.in_control and self._guiding):
            return
        self.last_guidance = guidance
        if self.config.guidance in (GuidanceMode.REPOSITION, GuidanceMode.OFFBOARD):
            point = guidance.lookahead_xy_m or self._project(guidance.course_deg)
            await self.command_point(*point)
        else:
            await self.command_course(guidance.course_deg)

    def _project(self, course_deg: float) -> tuple[float, float]:
        """A point `lookahead_s` ahead of the vehicle along `course_deg` (no path given)."""
        s = self.vehicle.state
        d = self.config.speed_mps * self.config.lookahead_s
        c = math.radians(course_deg)
        return s.x_m + d * math.sin(c), s.y_m + d * math.cos(c)

    async def _steer_loop(self) -> None:
        while True:
            await self._wake.wait()
            self._wake.clear()
            g, self._pending = self._pending, None
            if g is not None:
                await self._guide_until_superseded(g)

    async def _guide_until_superseded(self, g: Guidance) -> None:
        """Send g, but drop it the moment newer guidance is requested.

        Waiting out a lost ACK takes a command timeout per resend (1 s of host time,
        20 s of flight at a 20x mock); meanwhile the vehicle holds the old course. The
        newest guidance replaces the old anyway, so it is sent at once instead.
        """
        send = asyncio.create_task(self.guide(g), name=f"guide-{self.vehicle.system_id}")
        newer = asyncio.create_task(self._wake.wait())
        try:
            await asyncio.wait((send, newer), return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in (send, newer):
                task.cancel()
            await asyncio.gather(send, newer, return_exceptions=True)
        if send.cancelled():
            log.debug("vehicle %d: guidance superseded before its ACK", self.vehicle.system_id)
            return
        exc = send.exception()
        if isinstance(exc, LinkError):
            log.warning("vehicle %d: guidance not applied: %s", self.vehicle.system_id, exc)
        elif exc is not None:
            raise exc

    @abstractmethod
    async def start(self) -> StartupReport:
        """From any state to guided flight at the configured speed and altitude."""

    @abstractmethod
    async def command_course(self, course_deg: float) -> None:
        """Fly this course over ground (compass degrees) until told otherwise."""

    @abstractmethod
    async def command_point(self, x_m: float, y_m: float) -> None:
        """Fly toward this local point (the look-ahead fallback)."""

    @abstractmethod
    async def supervise(self) -> None:
        """Runs for the strategy's lifetime: keep (or yield) control after start()."""

    @abstractmethod
    async def shutdown(self, loiter: LoiterCircle | None = None) -> None:
        """End of mission: hand the vehicle to its configured exit mode.

        `loiter`, when given, is a zone-clear circle tangent to the vehicle's path
        (planner.geometry.loiter): a loiter exit holds that circle rather than circling
        wherever the vehicle happens to be.
        """

    async def restore_settings(self) -> None:
        """At a clean end, after `shutdown()`: put back the parameters `start()` changed.

        A no-op here; a family that changes vehicle settings at start-up (failsafes,
        fences) overrides it.
        """
        return None

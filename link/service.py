"""The ground-control service: vehicles + planner loop + guidance + events + mission record.

`GcsService` is an async context manager (STYLE 3): entering opens the mission
record, the .tlogs, every vehicle's MAVLink link (`link.hub.LinkHub`, whose
TaskGroup runs the transports and the heartbeat watchdog) and every vehicle's
autopilot strategy (whose TaskGroup runs its steering and supervision tasks);
leaving cancels and awaits all of them and closes the files, in reverse order.
`run(stop)` flies one mission:

1. every vehicle is brought into guided flight by its autopilot strategy
   (`link.autopilots`), each on its own: a vehicle whose start-up fails (no
   link, no heartbeat, a heartbeat under another system id, a step that fails)
   is logged with the reason and retried with backoff (1 s doubling to 30 s) for
   as long as the mission runs; a heartbeat from another autopilot family than
   `vehicles[].autopilot` (`AutopilotMismatch`) ends the run instead (exit 2).
   The mission starts once `min_vehicles` are in guided flight and flies with
   those; a vehicle that comes up later joins it as a rejoin (the planner
   replans with it). Fewer than `min_vehicles` before the mission's duration
   passes (on the vehicles' clocks) or before `stop` is set ends `run` with
   `QuorumNotReached`;
2. the mission clock is the vehicles' own clock (`gcs_mission.MissionClock`), so a
   simulator at any speedup is planned correctly with no flag; a vehicle is lost
   when its clock has not advanced for `heartbeat_timeout_s` of mission time
   while the others' did (a host stall loses nobody), and rejoins when it advances;
3. every `step_s` of mission time — and at once on an event (a vehicle lost or
   rejoined, a target popped up, a visit started) — `Planner.step` gets the World
   built from telemetry (positions dead-reckoned to now), the targets moved by the
   mission's motion model and the zones;
4. between planning steps each decision becomes guidance `guidance_per_step` times
   per planning period: a course from `planner.guidance.course_command` on the
   planned path (MAV_CMD_GUIDED_CHANGE_HEADING), or a look-ahead point
   (MAV_CMD_DO_REPOSITION), handed to the strategy without waiting (its steering
   task sends only the newest request);
5. every planning period the record gets decisions, vehicle states, target
   states and the elapsed time, and is committed (restart loses nothing); an
   optional observer (the web dashboard, `link.observer`) is handed a read-only view;
6. at the end (duration reached, or `stop` set by SIGINT/SIGTERM) the vehicles are
   told LOITER or RTL as configured, the summary (DESIGN §5) is recomputed from
   the telemetry trace, written to the log directory with figures, and stored in
   the record.

The hand-over (`_hand_over`): every vehicle whose strategy put it in guided flight
(`AutopilotStrategy.guided_by_us`) gets its exit — a zone-clear loiter or RTL — on
every way out: the normal end, SIGINT/SIGTERM, too few vehicles, an exception in
the planning loop, a fatal error in any task (a transport, a strategy). `run` does
it in a `finally` and `__aexit__` again for anything left, always before the links
close, within `exit_timeout_s`; a vehicle that cannot be reached is logged as an
error, never passed over in silence. After a clean end (the normal end, `stop`, or
too few vehicles) each such strategy's `restore_settings()` runs too; after an
error the vehicles keep the settings start-up gave them (their failsafes).
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import importlib
import json
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol, Self, TextIO

import numpy as np

from link.autopilots import make_strategy
from link.autopilots.base import AutopilotStrategy, Guidance, StartupReport
from link.codec import dialect
from link.commands import MavCmd
from link.config import Fleet, VehicleConfig
from link.connection import MavConnection
from link.errors import AutopilotMismatch, LinkError
from link.gcs_mission import ClockLag, MissionClock, MissionState, TraceWriter, VehicleSample
from link.geo import GeoFrame
from link.hub import LinkHub
from link.missionlog import EventRecord, MissionLog, TlogWriter
from link.observer import MissionObserver, PeriodView
from link.safety import SafetyPlan, hold_point
from link.sysid import autopilot_heartbeat, describe_mismatch
from link.tasks import TaskScope
from link.vehicle import EventKind, Vehicle, VehicleEvent
from planner.geometry.loiter import LoiterCircle, exit_loiter_circle, loiter_mode_is_clear
from planner.kinematics import COURSE_RESPONSE_S
from planner.scenario import Scenario
from planner.sim.metrics import summary_from_trace
from planner.units import G_MPS2, compass_deg_to_theta, theta_to_compass_deg
from planner.world import World

log = logging.getLogger(__name__)

TRACE_NAME = "trace.jsonl"
SUMMARY_NAME = "summary.json"
EXIT_LOITER_MARGIN_FRACTION = 0.3
"""End-of-mission loiter circles keep this fraction of the turn radius from every zone."""
VERSION_WAIT_S = 2.0
"""Host seconds to wait for AUTOPILOT_VERSION from a vehicle that answers under another id."""


async def _uncancellable(work: asyncio.Future[Any]) -> None:
    """Await `work` to its end even if the caller is cancelled meanwhile, then re-raise.

    A task that fails while the vehicles are being handed over cancels the task doing
    it (its TaskGroup aborts); the hand-over finishes first (it has its own deadline).
    """
    try:
        await asyncio.shield(work)
    except asyncio.CancelledError:
        await work
        raise


class QuorumNotReached(LinkError):
    """Fewer than `min_vehicles` came up before the mission's duration passed or a stop."""


StrategyFactory = Callable[[VehicleConfig, Vehicle], AutopilotStrategy]


class PlannerLike(Protocol):
    """What the service needs of `planner.planner.Planner`."""

    def step(self, world: World) -> Any: ...


Follower = Callable[[Any, float, float, float, float, float], tuple[float, float]]
"""(path, x, y, theta, speed, progress_m) -> (course_rad, progress_m)."""
LookAhead = Callable[[Any, float, float], tuple[float, float]]
"""(path, progress_m, distance_m) -> (x_m, y_m)."""


def default_planner(scenario: Scenario) -> PlannerLike:
    """planner.planner.Planner with the scenario's overrides."""
    mod = importlib.import_module("planner.planner")
    planner: PlannerLike = mod.Planner(mod.PlannerConfig.from_overrides(dict(scenario.planner)))
    return planner


def default_follower(lookahead_s: float) -> tuple[Follower, LookAhead]:
    """planner.guidance's course_command (feed-forward `lookahead_s`) and lookahead_point."""
    mod = importlib.import_module("planner.guidance")

    def follow(
        path: Any, x: float, y: float, theta: float, speed: float, progress: float
    ) -> tuple[float, float]:
        course, prog = mod.course_command(
            path, x, y, theta, speed, lookahead_s=lookahead_s, progress_hint_m=progress
        )
        return float(course), float(prog)

    def ahead(path: Any, progress: float, distance: float) -> tuple[float, float]:
        x, y = mod.lookahead_point(path, progress, distance)
        return float(x), float(y)

    return follow, ahead


@dataclass(frozen=True)
class GcsOptions:
    """How one `uavplan-gcs` run behaves."""

    log_dir: Path
    """Where the record, .tlogs, trace, summary and figures go."""
    duration_s: float | None = None
    """Mission time at which the mission ends; None = the scenario's duration_s."""
    progress_every_s: float = 60.0
    """Mission seconds between console progress lines."""
    guidance_per_step: int = 5
    """Guidance updates per planning period."""
    startup_timeout_s: float = 600.0
    """Host seconds to wait for `min_vehicles` in guided flight before giving up (the
    mission's duration, on the vehicles' clocks, bounds the wait too)."""
    min_vehicles: int = 1
    """Vehicles in guided flight before the mission clock starts."""
    retry_first_s: float = 1.0
    """Host seconds before a failed start-up is retried; doubles after every failure."""
    retry_max_s: float = 30.0
    """Longest wait between start-up attempts, host seconds."""
    exit_timeout_s: float = 15.0
    """Host seconds for the hand-over (exit commands to every vehicle, concurrently), and
    again for restoring their settings."""
    figures: bool = True
    course_response_s: float = COURSE_RESPONSE_S
    """Feed-forward of the path follower: the autopilot's course response time, seconds
    (ArduPlane's course loop, as `planner.kinematics.ArduPlaneLike` models it)."""


@dataclass
class _Follow:
    """What one vehicle is following now."""

    decision: Any = None
    """The planner's latest Decision for it."""
    progress_m: float = 0.0
    """Arc length already flown along the decision's path (the follower's hint)."""
    last_guided_t_s: float = -math.inf
    """Mission time of the last guidance computation."""
    last_course_deg: float | None = None
    last_sent_t_s: float = -math.inf
    """Mission time the last guidance was handed to the strategy."""


class GcsService:
    """One mission flown by the ground station (see the module docstring)."""

    def __init__(
        self,
        fleet: Fleet,
        scenario: Scenario,
        options: GcsOptions,
        *,
        fleet_path: Path | str = "",
        out: TextIO | None = None,
        wall: Callable[[], float] = time.time,
        perf: Callable[[], float] = time.perf_counter,
        planner: PlannerLike | None = None,
        follower: tuple[Follower, LookAhead] | None = None,
        strategy_factory: StrategyFactory = make_strategy,
        observer: MissionObserver | None = None,
    ) -> None:
        self.fleet = fleet
        self.scenario = scenario
        self.options = options
        self._fleet_path = str(fleet_path)
        self._out = out
        self._wall = wall
        self._perf = perf
        origin = fleet.origin.to_origin() if fleet.origin is not None else scenario.origin
        if origin is None:
            raise LinkError(f"{fleet_path}: origin: neither the fleet nor the scenario sets one")
        self.frame = GeoFrame(origin)
        self.end_s = scenario.duration_s if options.duration_s is None else options.duration_s
        self.configs: dict[int, VehicleConfig] = {v.id: v for v in fleet.vehicles}
        self._stack = contextlib.AsyncExitStack()
        self.hub = LinkHub(fleet.gcs, self.frame)
        self.record: MissionLog | None = None
        self._tlogs: dict[int, TlogWriter] = {}
        self._trace: TraceWriter | None = None
        self._vehicles: dict[int, Vehicle] = {}
        self._strategies: dict[int, AutopilotStrategy] = {}
        self._follow: dict[int, _Follow] = {}
        self._wakeup = asyncio.Event()
        self._heard: dict[int, float] = {}
        """Mission time each vehicle was last heard: its latest timestamped message's own
        time, plus its clock's lag behind the mission clock (`ClockLag`)."""
        self._lag: dict[int, ClockLag] = {}
        self._last_tb: dict[int, int] = {}
        self._objective = ""
        self.summary: dict[str, Any] | None = None
        self._planner = planner
        self._follower = follower
        self._make_strategy = strategy_factory
        self._ready: dict[int, StartupReport] = {}
        """Vehicles in guided flight, handed to the planner (their start-up reports)."""
        self._ready_changed = asyncio.Event()
        self._joined: set[int] = set()
        """Vehicles whose clocks the mission loop reads (ready and anchored)."""
        self._attempts: dict[int, int] = {}
        self._last_failure: dict[int, str] = {}
        """Vehicle id -> why its latest start-up attempt failed."""
        self._handed_over: dict[int, bool] = {}
        """Vehicle id -> its exit command was confirmed (False: tried and failed)."""
        self._restored = False
        self._flying = False
        """True once the mission loop runs (the quorum was reached)."""
        self._observer = observer
        self._planner_ready: asyncio.Future[None] | None = None
        """The default planner being built (see __aenter__)."""
        """Handed a read-only PeriodView every planning period (the web dashboard)."""

    # ---- lifecycle -----------------------------------------------------------------

    async def __aenter__(self) -> Self:
        # The planner's imports and set-up take seconds on a loaded host: in a worker
        # thread, so that neither the heartbeats (a stall with the failsafe armed is a GCS
        # silence of FS_LONG_TIMEOUT) nor the vehicles' start-ups wait for them.
        if self._planner is None or self._follower is None:
            self._planner_ready = asyncio.ensure_future(asyncio.to_thread(self._build_planner))
        await self._stack.__aenter__()
        try:
            log_dir = self.options.log_dir
            self.record = MissionLog.open(
                log_dir,
                name=self.scenario.name,
                scenario_path=self.scenario.path,
                fleet_path=self._fleet_path,
                wall=self._wall,
            )
            self._stack.callback(self.record.close)
            self._trace = TraceWriter(log_dir / TRACE_NAME)
            self._stack.callback(self._trace.close)
            await self._stack.enter_async_context(self.hub)
            for vc in self.fleet.vehicles:
                v = await self.hub.add_vehicle(
                    vc.mav_system_id, vc.connection, signing_key_hex=self.fleet.signing_key_for(vc)
                )
                tlog = TlogWriter(log_dir / f"vehicle-{vc.id}.tlog", wall=self._wall)
                self._stack.callback(tlog.close)
                self._tap(self.hub.connections[vc.connection], v, tlog)
                self._tlogs[vc.id] = tlog
                self._vehicles[vc.id] = v
                self._follow[vc.id] = _Follow()
                self._strategies[vc.id] = await self._stack.enter_async_context(
                    self._make_strategy(vc, v)
                )
                self._strategies[vc.id].configure_safety(self._safety_plan(vc))
                self._strategies[vc.id].hold_point = functools.partial(self._hold_point, vc.id)
        except BaseException:
            await self._stack.aclose()
            raise
        return self

    async def __aexit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            await self._hand_over()  # anything `run` did not hand over, links still open
        finally:
            await self._stack.__aexit__(et, e, tb)

    def _build_planner(self) -> None:
        """The default planner and follower, where the caller gave none (a worker thread)."""
        if self._planner is None:
            self._planner = default_planner(self.scenario)
        if self._follower is None:
            self._follower = default_follower(self.options.course_response_s)

    def _safety_plan(self, vc: VehicleConfig) -> SafetyPlan:
        """The zones and failsafe for `vc` (with the owner's values an earlier GCS recorded)."""
        assert self.record is not None
        previous = [(r.name, r.previous) for r in self.record.settings(vc.id)]
        return SafetyPlan.for_vehicle(self.fleet, vc, self.scenario.forbidden, self.frame, previous)

    def _record_settings(self, vid: int) -> None:
        """Into the mission record: the parameters start-up changed, with previous values."""
        if self.record is not None:
            self.record.add_settings(vid, self._strategies[vid].settings_changes)

    def _tap(self, conn: MavConnection, v: Vehicle, tlog: TlogWriter) -> None:
        """Copy every frame to and from `v` into its .tlog (and wake the loop on positions)."""
        handle = v.handle_message

        def incoming(msg: Any) -> None:
            tlog.write(msg.get_msgbuf())
            handle(msg)

        conn.attach(v.system_id, incoming)
        send = v.send

        def outgoing(msg: Any) -> None:
            send(msg)
            buf = msg.get_msgbuf()
            if buf:
                tlog.write(buf)

        v.send = outgoing  # type: ignore[method-assign]
        v.add_listener("GLOBAL_POSITION_INT", lambda _m: self._wakeup.set())

    # ---- the mission ---------------------------------------------------------------

    async def run(self, stop: asyncio.Event) -> dict[str, Any]:
        """Fly the mission until its end or until `stop` is set; return the summary.

        Raises `QuorumNotReached` when fewer than `min_vehicles` ever come up. On every
        way out, the vehicles put in guided flight are handed over before it returns.
        """
        clean = False
        try:
            try:
                async with TaskScope() as starts:
                    for vid in self._vehicles:
                        starts.start(self._start_vehicle(vid), name=f"startup-{vid}")
                    status, now, state = await self._mission(stop)
                # Start-ups are over (cancelled) before the hand-over: none re-enters GUIDED.
            except QuorumNotReached:
                clean = True
                raise
            summary = await self._finish(status, now, state)
            clean = True
            return summary
        finally:
            await self._hand_over()
            if clean:
                await self._restore_settings()

    async def _mission(self, stop: asyncio.Event) -> tuple[str, float, MissionState | None]:
        """Wait for the quorum, then plan and guide until the end: (status, time, state)."""
        assert self.record is not None
        record = self.record
        # A record that never got past start-up (no vehicle clock in it) is a fresh start.
        resumed = record.resumed and bool(record.clocks())
        start_s = record.elapsed_s if resumed else 0.0
        await self._await_quorum(stop, start_s)
        self._flying = True
        airborne = {
            vid: all(st.step != "on-ground" for st in rep.steps) for vid, rep in self._ready.items()
        }
        clock = MissionClock(
            anchor_at_zero=all(airborne.values()) and not resumed,
            start_s=start_s,
            records=record.clocks() if resumed else None,
        )
        self._joined = set(self._ready)
        turn_r = {vid: self._strategies[vid].planner_turn_radius_m for vid in self._vehicles}
        state = MissionState(
            self.scenario,
            turn_r,
            {vid: c.max_bank_deg for vid, c in self.configs.items()},
            start_s=start_s,
            targets=record.targets() if resumed else None,
        )
        if self._planner_ready is not None:
            await self._planner_ready
        planner = self._planner
        assert planner is not None  # built in __aenter__'s thread
        self._objective = str(getattr(getattr(planner, "config", None), "objective", ""))
        self._readback_clocks(clock)
        now = clock.now_s
        record.add_event(
            now,
            "resume" if resumed else "start",
            detail=json.dumps(
                {
                    "elapsed_s": start_s,
                    "last_visit_s": {str(t.id): t.last_visit_s for t in state.targets},
                    "turn_radius_m": {str(k): round(turn_r[k], 1) for k in sorted(self._ready)},
                    "vehicles": sorted(self._ready),
                }
            ),
        )
        record.checkpoint(now)
        self._say(
            f"uavplan-gcs: {'resuming' if resumed else 'starting'} {self.scenario.name} "
            f"at t={now:.0f} s, {len(self._ready)}/{len(self._vehicles)} vehicles, "
            f"until t={self.end_s:.0f} s"
        )
        status = await self._loop(stop, clock, state, planner)
        return status, clock.now_s, state

    async def _await_quorum(self, stop: asyncio.Event, start_s: float) -> None:
        """Until `min_vehicles` are ready; `QuorumNotReached` after the mission's duration
        (the fastest vehicle clock heard, or host time) or `startup_timeout_s`, or on stop."""
        need = self.options.min_vehicles
        budget_s = self.end_s - start_s
        t0 = time.monotonic()
        vt0: dict[int, float] = {}
        while len(self._ready) < need:
            waited = time.monotonic() - t0
            for vid, v in self._vehicles.items():
                vt = v.vehicle_time_s()
                if math.isfinite(vt):
                    waited = max(waited, vt - vt0.setdefault(vid, vt))
            why = ""
            if stop.is_set():
                why = "stopped before the mission started"
            elif waited >= budget_s:
                why = f"the mission's {budget_s:g} s passed"
            elif time.monotonic() - t0 >= self.options.startup_timeout_s:
                why = f"{self.options.startup_timeout_s:g} s of start-up passed"
            if why:
                raise QuorumNotReached(self._quorum_message(why))
            self._ready_changed.clear()
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(0.1):
                    await self._ready_changed.wait()

    def _quorum_message(self, why: str) -> str:
        down = sorted(set(self._vehicles) - set(self._ready))
        reasons = "; ".join(
            f"vehicle {vid}: {self._last_failure.get(vid, 'still starting')}" for vid in down
        )
        return (
            f"{len(self._ready)} of {len(self._vehicles)} vehicles in guided flight, "
            f"--min-vehicles {self.options.min_vehicles} needed; {why} ({reasons})"
        )

    async def _start_vehicle(self, vid: int) -> None:
        """Bring one vehicle into guided flight, retrying with backoff until it is.

        Every failure is logged with its reason. Runs until the vehicle is ready or the
        mission ends (then it is cancelled); a vehicle ready after the mission started
        joins it in `_loop` as a rejoin.
        """
        strategy = self._strategies[vid]
        delay = self.options.retry_first_s
        while True:
            attempt = self._attempts[vid] = self._attempts.get(vid, 0) + 1
            try:
                reason = await self._heard_or_reason(vid, delay)
                if reason is None:
                    report = await strategy.start()
                    break
            except AutopilotMismatch as exc:  # the wrong strategy: retrying cannot help
                index = next(i for i, c in enumerate(self.fleet.vehicles) if c.id == vid)
                raise AutopilotMismatch(
                    exc.system_id, f"vehicles[{index}].autopilot", exc.expected, exc.seen
                ) from None
            except LinkError as exc:  # a StartupError names the step that failed
                reason = str(exc)
            self._last_failure[vid] = reason
            log.warning(
                "vehicle %d: start-up attempt %d failed: %s; retrying in %g s",
                vid,
                attempt,
                reason,
                delay,
            )
            await asyncio.sleep(delay)
            delay = min(2.0 * delay, self.options.retry_max_s)
        self._ready[vid] = report
        self._record_settings(vid)
        self._last_failure.pop(vid, None)
        measured, ideal = strategy.measured_turn_radius_m, self.configs[vid].ideal_turn_radius_m()
        if measured is not None and measured < ideal:
            log.warning(
                "vehicle %d: calibration turn measured %.0f m, below the %.0f m of the bank "
                "limit: not used (telemetry gaps on a loaded host?)",
                vid,
                measured,
                ideal,
            )
        self._say(
            f"  vehicle {vid}: guided, planning with turn radius "
            f"{report.planner_turn_radius_m:.0f} m"
            + (f" (start-up attempt {attempt})" if attempt > 1 else "")
        )
        self._ready_changed.set()
        self._wakeup.set()
        if not self._flying and len(self._ready) < self.options.min_vehicles:
            await self._hold(vid)

    async def _hold(self, vid: int) -> None:
        """Until the mission starts, circle a zone-clear point instead of flying on.

        A vehicle ready before `min_vehicles` are would otherwise hold its last course
        in GUIDED for as long as the others take; it circles `_hold_point` by a guided
        reposition that the planner's first course command replaces.
        """
        point = self._hold_point(vid)
        if point is None:
            return
        try:
            await self._strategies[vid].command_point(*point)
        except LinkError as exc:
            log.warning("vehicle %d: hold while waiting for the others refused: %s", vid, exc)
        else:
            log.info("vehicle %d: circling (%.0f, %.0f) until the mission starts", vid, *point)

    def _hold_point(self, vid: int) -> tuple[float, float] | None:
        """Where `vid` should circle now (`link.safety.hold_point`), or None (no position).

        Where it is, far from the zones; near one, the centre of a zone-clear circle
        tangent to its path; inside one, the nearest way out.
        """
        s = self._vehicles[vid].state
        if not all(math.isfinite(c) for c in (s.x_m, s.y_m, s.course_deg)):
            return None
        return hold_point(
            s.x_m,
            s.y_m,
            s.course_deg,
            self._strategies[vid].planner_turn_radius_m,
            self._zones_xyr(),
        )

    def _zones_xyr(self) -> np.ndarray:
        return np.array(
            [(z.x_m, z.y_m, z.radius_m) for z in self.scenario.forbidden], dtype=np.float64
        ).reshape(-1, 3)

    async def _heard_or_reason(self, vid: int, wait_s: float) -> str | None:
        """None once the vehicle's heartbeat is heard; else, after `wait_s`, why not."""
        v = self._vehicles[vid]
        try:
            await v.wait_heartbeat(wait_s)
            return None
        except TimeoutError:
            pass
        vc = self.configs[vid]
        conn = v.connection
        err = getattr(conn.transport, "last_error", None)
        if err is not None:
            return f"cannot connect to {vc.connection}: {err}"
        for seen, msgs in sorted(conn.foreign.items()):
            hb = msgs.get("HEARTBEAT")
            if hb is None or not autopilot_heartbeat(hb):
                continue
            version = msgs.get("AUTOPILOT_VERSION") or await self._ask_version(conn, seen)
            index = next(i for i, c in enumerate(self.fleet.vehicles) if c.id == vid)
            # The hub keys vehicles by system id: the fleet file may only take the id
            # seen if no other vehicle has it.
            taken = any(c.mav_system_id == seen for c in self.fleet.vehicles)
            return describe_mismatch(
                vc.connection,
                v.system_id,
                seen,
                hb,
                version,
                fleet_field=None if taken else f"vehicles[{index}].system_id",
            )
        return f"no heartbeat from system id {v.system_id} on {vc.connection} in {wait_s:g} s"

    async def _ask_version(self, conn: MavConnection, system_id: int) -> Any | None:
        """AUTOPILOT_VERSION from a system id nobody registered (None if it does not say)."""
        request = conn.mav.command_long_encode(
            system_id,
            1,
            MavCmd.REQUEST_MESSAGE,
            0,
            float(dialect.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
            0,
            0,
            0,
            0,
            0,
            0,
        )
        try:
            return await conn.request_foreign(
                system_id, "AUTOPILOT_VERSION", request, VERSION_WAIT_S
            )
        except TimeoutError:
            return None

    def _join_late(self, clock: MissionClock, state: MissionState) -> list[int]:
        """Vehicles that came up after the mission started: anchor their clocks, plan them."""
        late = sorted(set(self._ready) - self._joined)
        for vid in late:
            tb = self._vehicles[vid].state.time_boot_ms
            if tb is not None:
                clock.join(vid, tb / 1000.0, tolerance_s=self.fleet.gcs.heartbeat_timeout_s)
            state.set_turn_radius(vid, self._strategies[vid].planner_turn_radius_m)
            self._joined.add(vid)
        return late

    def _readback_clocks(self, clock: MissionClock) -> None:
        """Map each joined vehicle's latest clock reading to mission time (when last heard).

        A vehicle whose clock runs behind the others' (another simulator at a speed-up) is
        heard at its reading's time plus that lag, so it is judged alive while it talks,
        and its position is not extrapolated over the lag.
        """
        fresh: dict[int, float] = {}
        for vid in self._joined:
            tb = self._vehicles[vid].state.time_boot_ms
            if tb is not None and tb != self._last_tb.get(vid):
                self._last_tb[vid] = tb
                fresh[vid] = clock.mission_time(vid, tb / 1000.0)
        now = clock.now_s  # after every vehicle's reading: the lags are against the same now
        for vid, t in fresh.items():
            lag = self._lag.setdefault(vid, ClockLag()).update(now, t)
            self._heard[vid] = t + lag

    def _liveness(self, now: float) -> dict[int, bool]:
        """Who is alive, judged on the mission clock the other vehicles keep advancing.

        A vehicle is lost once `heartbeat_timeout_s` of mission time has passed since
        its clock last advanced. A stall of the GCS or of a simulator stops every
        clock together and loses nobody; when every vehicle falls silent the mission
        clock stops and `_loop` ends the mission after a while of host time.
        """
        timeout = self.fleet.gcs.heartbeat_timeout_s
        return {
            vid: vid in self._joined and now - self._heard.get(vid, -math.inf) < timeout
            for vid in self._vehicles
        }

    async def _loop(
        self, stop: asyncio.Event, clock: MissionClock, state: MissionState, planner: PlannerLike
    ) -> str:
        record = self.record
        assert record is not None
        step = self.scenario.step_s
        guidance_dt = step / max(1, self.options.guidance_per_step)
        next_plan = clock.now_s
        every = self.options.progress_every_s
        next_progress = math.floor(clock.now_s / every + 1) * every
        alive = {vid: vid in self._joined for vid in self._vehicles}
        late: set[int] = set()
        """Vehicles that came up after the start and have not been seen alive yet."""
        self._positions(clock)  # reports from start-up are not the mission's
        last_now, frozen_since = clock.now_s, time.monotonic()
        # Host seconds without any vehicle clock advancing after which the mission ends.
        silent_limit_s = max(10.0, 3.0 * self.fleet.gcs.heartbeat_timeout_s)
        replan_reason = "start"
        timeout = self.fleet.gcs.heartbeat_timeout_s
        while not stop.is_set():
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(0.1):
                    await self._wakeup.wait()
            self._wakeup.clear()
            while not self.hub.events.empty():
                self._on_vehicle_event(self.hub.events.get_nowait())
            # The clocks first: a vehicle that came up (during a long planning step, say)
            # is anchored against the mission time of now, not of the last pass.
            self._readback_clocks(clock)
            late.update(self._join_late(clock, state))
            self._readback_clocks(clock)
            now = clock.now_s
            if now >= self.end_s:
                return "finished"
            live = self._liveness(now)
            if any(alive[v] and not up for v, up in live.items()):
                # Confirm a loss after the other links had their turn: a backlog read from
                # one connection first must not make the others look silent.
                await asyncio.sleep(0.01)
                self._readback_clocks(clock)
                now = clock.now_s
                live = self._liveness(now)
            for vid, up in live.items():
                if up != alive[vid]:
                    alive[vid] = up
                    if not up:
                        self._follow[vid].decision = None
                    kind = "rejoined" if up else "lost"
                    t_event, note = now, ""
                    if up:
                        detail = f"silent {now - self._heard.get(vid, now):.1f} s"
                        if vid in late:
                            late.discard(vid)
                            detail = f"came up late, start-up attempt {self._attempts.get(vid, 1)}"
                            note = f" ({detail})"
                    else:
                        # Lost is a fact of the vehicle's clock: `timeout` of silence after it
                        # was last heard. The record dates it there; a pass that comes late
                        # (a planning step, a loaded host) only notices it late, and says so.
                        t_event = min(now, self._heard.get(vid, now) + timeout)
                        detail = f"silent {timeout:g} s; noticed at t={now:.1f} s"
                    record.add_event(t_event, kind, vehicle_id=vid, detail=detail)
                    self._say(f"  t={now:7.1f} s  vehicle {vid} {kind}{note}")
                    replan_reason = replan_reason or f"vehicle {vid} {kind}"
            if now > last_now:
                last_now, frozen_since = now, time.monotonic()
            elif time.monotonic() - frozen_since > silent_limit_s:
                record.add_event(now, "error", detail="every vehicle silent; ending the mission")
                self._say(f"uavplan-gcs: every vehicle silent for {silent_limit_s:g} s; ending")
                return "stopped"
            # Every position report since the last pass, at its own time (before the targets
            # move on to now): a pass that comes late loses no visit and dates it right.
            for t_visit, tid, vid in state.observe_tracks(self._positions(clock), alive):
                record.add_visit(t_visit, tid, vid)
                replan_reason = replan_reason or f"visit {tid}"
            for tid in state.advance_to(now):
                record.add_event(now, "popup", target_id=tid, detail=f"target {tid} appeared")
                self._say(f"  t={now:7.1f} s  target {tid} popped up")
                replan_reason = replan_reason or f"pop-up target {tid}"
            samples = self._samples(now, alive)
            if now >= next_plan or replan_reason:
                await self._plan(now, planner, state, samples)
                next_plan = (math.floor(now / step + 1e-9) + 1) * step
                replan_reason = ""
                self._log_period(now, samples, state, clock)
            self._guide(now, samples, guidance_dt)
            if now >= next_progress:
                self._progress(now, samples, state)
                next_progress += every
        return "stopped"

    def _on_vehicle_event(self, ev: VehicleEvent) -> None:
        """Link-layer events: mode changes go to the log (liveness is judged in _liveness)."""
        if ev.kind is EventKind.MODE_CHANGED:
            log.info("vehicle %d: mode %s -> %s", ev.system_id, ev.previous_mode, ev.mode)

    def _vid_of(self, system_id: int) -> int | None:
        for vid, c in self.configs.items():
            if c.mav_system_id == system_id:
                return vid
        return None

    def _positions(self, clock: MissionClock) -> dict[int, list[tuple[float, float, float]]]:
        """Each vehicle's position reports since the last call, as (mission t_s, x_m, y_m)."""
        out: dict[int, list[tuple[float, float, float]]] = {}
        for vid, v in self._vehicles.items():
            track = []
            for boot_s, x, y in v.take_positions():
                t = clock.earlier_time(vid, boot_s)
                if t is not None:
                    track.append((t, x, y))
            out[vid] = track
        return out

    def _samples(self, now: float, alive: dict[int, bool]) -> dict[int, VehicleSample]:
        """Every vehicle's telemetry, dead-reckoned from its own clock's time to now."""
        out: dict[int, VehicleSample] = {}
        for vid in sorted(self._joined):
            st = self._vehicles[vid].state
            if not st.has_position:
                continue
            speed = st.groundspeed_mps if math.isfinite(st.groundspeed_mps) else 0.0
            # MAVLink roll is positive right-wing-down (a right turn: the course falls)
            bank = math.radians(st.bank_deg) if math.isfinite(st.bank_deg) else 0.0
            turn_rate = -G_MPS2 * math.tan(bank) / max(speed, 1.0)
            sample = VehicleSample(
                vid,
                st.x_m,
                st.y_m,
                float(compass_deg_to_theta(st.course_deg)),
                speed,
                self._heard.get(vid, now),
                alive=alive[vid],
                turn_rate_rps=turn_rate,
            )
            out[vid] = sample.extrapolated(now) if sample.alive else sample
        return out

    async def _plan(
        self,
        now: float,
        planner: PlannerLike,
        state: MissionState,
        samples: dict[int, VehicleSample],
    ) -> None:
        """One planning period. The step runs in a worker thread: a slow one (a patrol
        re-plan, a loaded host) must not stop the heartbeats the autopilots' failsafe
        counts, nor telemetry. The loop waits for it, so nothing else touches `state`."""
        record = self.record
        assert record is not None
        world = state.world([samples[v] for v in sorted(samples)])

        def step() -> tuple[Any, float]:
            t0 = self._perf()
            result = planner.step(world)
            return result, (self._perf() - t0) * 1000.0

        result, plan_ms = await asyncio.to_thread(step)
        for d in result.decisions:
            f = self._follow.get(d.vehicle_id)
            if f is None:
                continue
            if f.decision is None or d.path is not f.decision.path:
                f.progress_m = 0.0
            f.decision = d
            f.last_guided_t_s = -math.inf  # steer on the new decision at once
            record.add_decision(
                now,
                d.vehicle_id,
                d.target_id,
                str(d.mode),
                float(theta_to_compass_deg(d.course_rad)),
                plan_ms,
            )

    def _log_period(
        self,
        now: float,
        samples: dict[int, VehicleSample],
        state: MissionState,
        clock: MissionClock,
    ) -> None:
        record = self.record
        assert record is not None and self._trace is not None
        assigned = {
            vid: (f.decision.target_id if f.decision is not None else None)
            for vid, f in self._follow.items()
        }
        ordered = [samples[v] for v in sorted(samples)]
        for s in ordered:
            record.add_vehicle_state(
                now,
                s.id,
                s.x_m,
                s.y_m,
                float(theta_to_compass_deg(s.course_rad)),
                s.speed_mps,
                s.alive,
                assigned.get(s.id),
            )
        for rec in state.target_records():
            record.set_target(rec)
        for vid, c in clock.records().items():
            record.set_clock(vid, c.offset_s, c.last_boot_s)
        self._trace.write(now, ordered, assigned, state.targets)
        record.checkpoint(now)
        self._trace.flush()
        for tlog in self._tlogs.values():
            tlog.flush()
        if self._observer is not None:
            decisions = {vid: (f.decision, f.progress_m) for vid, f in self._follow.items()}
            view = PeriodView(now, samples, decisions, self._vehicles, state.targets, record)
            self._observer.period(view)

    def _guide(self, now: float, samples: dict[int, VehicleSample], guidance_dt: float) -> None:
        """Turn each decision into guidance for its vehicle (at most every guidance_dt)."""
        for vid, f in self._follow.items():
            s = samples.get(vid)
            d = f.decision
            if s is None or d is None or not s.alive or now - f.last_guided_t_s < guidance_dt:
                continue
            f.last_guided_t_s = now
            ahead: tuple[float, float] | None = None
            if d.path is None:
                course = float(d.course_rad)
            else:
                assert self._follower is not None
                follow, look = self._follower
                course, f.progress_m = follow(
                    d.path, s.x_m, s.y_m, s.course_rad, s.speed_mps, f.progress_m
                )
                cfg = self.configs[vid]
                ahead = look(d.path, f.progress_m, cfg.speed_mps * cfg.lookahead_s)
            course_deg = float(theta_to_compass_deg(course))
            # Unchanged course: resend only now and then (the strategy keeps the last one).
            if (
                f.last_course_deg is not None
                and abs((course_deg - f.last_course_deg + 180.0) % 360.0 - 180.0) < 0.5
                and now - f.last_sent_t_s < 2.0
            ):
                continue
            f.last_course_deg = course_deg
            f.last_sent_t_s = now
            self._strategies[vid].request(Guidance(course_deg, ahead))

    def _progress(self, now: float, samples: dict[int, VehicleSample], state: MissionState) -> None:
        n_alive = sum(1 for s in samples.values() if s.alive)

        def tgt(f: _Follow) -> str:
            t = None if f.decision is None else f.decision.target_id
            return "-" if t is None else str(t)

        tgts = " ".join(f"{vid}->{tgt(f)}" for vid, f in sorted(self._follow.items()))
        fresh = state.freshness()
        idle = "-"
        if fresh.worst_target is not None:
            idle = f"{fresh.worst_idle_s:.0f} s (target {fresh.worst_target})"
        self._say(
            f"  t={now:7.1f} s  alive {n_alive}/{len(self._vehicles)}  "
            f"information {state.total_information():6.3f}  "
            f"coverage {fresh.visited}/{fresh.appeared}  worst idle {idle}  targets {tgts}"
        )

    def _say(self, line: str) -> None:
        if self._out is not None:
            print(line, file=self._out, flush=True)

    # ---- the end -------------------------------------------------------------------

    async def _finish(
        self, status: str, now: float, state: MissionState | None = None
    ) -> dict[str, Any]:
        record = self.record
        assert record is not None and self._trace is not None
        await self._hand_over()
        record.add_event(now, "finish" if status == "finished" else "stop", detail=status)
        record.checkpoint(now)
        self._trace.flush()
        # Summary and figures in a worker thread: heartbeats go on meanwhile (the vehicles
        # loiter with the GCS failsafe still set until the settings are restored).
        # (The record is read here: its sqlite connection belongs to this thread.)
        summary = await asyncio.to_thread(self._summary, record.plan_times_ms())
        record.finish(status, summary)
        out = self.options.log_dir / SUMMARY_NAME
        out.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        self.summary = summary
        if self.options.figures:
            await asyncio.to_thread(self._figures, record.events())
        self._say(f"uavplan-gcs: mission {status} at t={now:.0f} s; summary in {out}")
        return summary

    async def _hand_over(self) -> None:
        """Every vehicle this GCS put in guided flight gets its exit (`on_exit`), once.

        Called on every way out while the links are open; all vehicles at once, within
        `exit_timeout_s`. Guidance stops first, so no course command follows the exit.
        A vehicle lost to the planner is still tried (a one-way link may carry it).
        """
        owed = [
            vid
            for vid, ap in self._strategies.items()
            if ap.guided_by_us and vid not in self._handed_over
        ]
        for vid in owed:
            self._handed_over[vid] = False
            self._strategies[vid].hold_guidance()

        async def one(vid: int) -> None:
            exit_mode = self.configs[vid].on_exit.value
            try:
                async with asyncio.timeout(self.options.exit_timeout_s):
                    await self._strategies[vid].shutdown(self._exit_circle(vid))
            except Exception as exc:  # every vehicle is tried, whatever one of them raises
                why = str(exc) or type(exc).__name__
                log.error(
                    "vehicle %d: NOT handed over: exit (%s) not confirmed: %s; it may still "
                    "be in GUIDED on its last course",
                    vid,
                    exit_mode,
                    why,
                )
                self._say(f"uavplan-gcs: vehicle {vid} NOT handed over ({exit_mode}): {why}")
            else:
                self._handed_over[vid] = True

        await _uncancellable(asyncio.gather(*(one(vid) for vid in owed)))

    def _exit_circle(self, vid: int) -> LoiterCircle | None:
        """A zone-clear loiter circle for `vid`'s exit, or None (LOITER mode here is clear,
        or its position is unknown)."""
        s = self._vehicles[vid].state
        if not (math.isfinite(s.x_m) and math.isfinite(s.course_deg)):
            return None
        zones = self._zones_xyr()
        r = self._strategies[vid].planner_turn_radius_m
        margin = EXIT_LOITER_MARGIN_FRACTION * r
        if loiter_mode_is_clear(s.x_m, s.y_m, r, zones, margin):
            return None  # the autopilot's own LOITER here stays clear of every zone
        pose = (s.x_m, s.y_m, float(compass_deg_to_theta(s.course_deg)))
        return exit_loiter_circle(pose, r, zones, margin_m=margin)

    async def _restore_settings(self) -> None:
        """At a clean end: each strategy that took its vehicle puts back what it changed."""
        if self._restored:
            return
        self._restored = True
        vids = [vid for vid, ap in self._strategies.items() if ap.guided_by_us]

        async def one(vid: int) -> None:
            try:
                async with asyncio.timeout(self.options.exit_timeout_s):
                    await self._strategies[vid].restore_settings()
                if self.record is not None and self._strategies[vid].settings_changes == ():
                    self.record.mark_restored(vid)
            except Exception as exc:  # every vehicle is tried
                log.error("vehicle %d: settings not restored: %s", vid, exc)

        await _uncancellable(asyncio.gather(*(one(vid) for vid in vids)))

    def _summary(self, plan_times_ms: Sequence[float]) -> dict[str, Any]:
        """The summary (DESIGN §5) from the trace, with the record's planning times."""
        trace = self.options.log_dir / TRACE_NAME
        summary = summary_from_trace(trace, self.scenario, objective=self._objective)
        times = np.asarray(plan_times_ms, dtype=np.float64)
        if times.size:
            summary["plan_time_ms"] = {
                "median": round(float(np.median(times)), 4),
                "p95": round(float(np.percentile(times, 95)), 4),
                "max": round(float(times.max()), 4),
            }
        summary["replans"] = int(times.size)
        return summary

    def _figures(self, recorded: Sequence[EventRecord]) -> None:
        """The mission's figures, labelled with the record's `recorded` events."""
        try:
            from link.gcs_figures import draw_figures

            labels = {"lost": "lost UAV {v}", "rejoined": "UAV {v} back", "popup": "pop-up {t}"}
            events = [
                (e.t_s, labels[e.kind].format(v=e.vehicle_id, t=e.target_id))
                for e in recorded
                if e.kind in labels
            ]
            draw_figures(
                self.options.log_dir / TRACE_NAME,
                self.scenario,
                self.options.log_dir,
                events=events,
                summary=self.summary,
            )
        except Exception:
            log.exception("figures could not be drawn")

"""The ground-control service: vehicles + planner loop + guidance + events + mission record.

`GcsService` is an async context manager (STYLE 3): entering opens the mission
record, the .tlogs, every vehicle's MAVLink link (`link.hub.LinkHub`, whose
TaskGroup runs the transports and the heartbeat watchdog) and every vehicle's
autopilot strategy (whose TaskGroup runs its steering and supervision tasks);
leaving cancels and awaits all of them and closes the files, in reverse order.
`run(stop)` flies one mission:

1. every vehicle is brought into guided flight by its autopilot strategy
   (`link.autopilots`), concurrently;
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
   states and the elapsed time, and is committed (restart loses nothing);
6. at the end (duration reached, or `stop` set by SIGINT/SIGTERM) the vehicles are
   told LOITER or RTL as configured, the summary (DESIGN §5) is recomputed from
   the telemetry trace, written to the log directory with figures, and stored in
   the record.
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol, Self, TextIO

import numpy as np

from link.autopilots import make_strategy
from link.autopilots.base import AutopilotStrategy, Guidance, StartupReport
from link.config import Fleet, VehicleConfig
from link.connection import MavConnection
from link.errors import LinkError
from link.gcs_mission import MissionClock, MissionState, TraceWriter, VehicleSample
from link.geo import GeoFrame
from link.hub import LinkHub
from link.missionlog import MissionLog, TlogWriter
from link.vehicle import EventKind, Vehicle, VehicleEvent
from planner.kinematics import ArduPlaneLike
from planner.loiter import LoiterCircle, exit_loiter_circle, loiter_mode_is_clear
from planner.metrics import summary_from_trace
from planner.scenario import Scenario
from planner.units import compass_deg_to_theta, theta_to_compass_deg
from planner.world import World

log = logging.getLogger(__name__)

TRACE_NAME = "trace.jsonl"
SUMMARY_NAME = "summary.json"
EXIT_LOITER_MARGIN_FRACTION = 0.3
"""End-of-mission loiter circles keep this fraction of the turn radius from every zone."""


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
    """Host seconds to bring every vehicle into guided flight (a real take-off is slow; the
    strategy's own per-step budgets usually fail first, naming the step)."""
    figures: bool = True
    course_response_s: float = ArduPlaneLike.course_time_constant_s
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
        """Mission time of each vehicle's latest timestamped message."""
        self._objective = ""
        self.summary: dict[str, Any] | None = None
        self._planner = planner
        self._follower = follower

    # ---- lifecycle -----------------------------------------------------------------

    async def __aenter__(self) -> Self:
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
                    make_strategy(vc, v)
                )
        except BaseException:
            await self._stack.aclose()
            raise
        return self

    async def __aexit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self._stack.__aexit__(et, e, tb)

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
        """Fly the mission until its end or until `stop` is set; return the summary."""
        assert self.record is not None
        record = self.record
        # A record that never got past start-up (no vehicle clock in it) is a fresh start.
        resumed = record.resumed and bool(record.clocks())
        start_s = record.elapsed_s if resumed else 0.0
        airborne = await self._bring_up(stop)
        if stop.is_set():
            return await self._finish("stopped", start_s)
        clock = MissionClock(
            anchor_at_zero=all(airborne.values()) and not resumed,
            start_s=start_s,
            records=record.clocks() if resumed else None,
        )
        turn_r = {vid: self._strategies[vid].planner_turn_radius_m for vid in self._vehicles}
        state = MissionState(
            self.scenario,
            turn_r,
            {vid: c.max_bank_deg for vid, c in self.configs.items()},
            start_s=start_s,
            targets=record.targets() if resumed else None,
        )
        planner = self._planner or default_planner(self.scenario)
        self._objective = str(getattr(getattr(planner, "config", None), "objective", ""))
        if self._follower is None:
            self._follower = default_follower(self.options.course_response_s)
        self._readback_clocks(clock)
        now = clock.now_s
        record.add_event(
            now,
            "resume" if resumed else "start",
            detail=json.dumps(
                {
                    "elapsed_s": start_s,
                    "last_visit_s": {str(t.id): t.last_visit_s for t in state.targets},
                    "turn_radius_m": {str(k): round(r, 1) for k, r in turn_r.items()},
                }
            ),
        )
        record.checkpoint(now)
        self._say(
            f"uavplan-gcs: {'resuming' if resumed else 'starting'} {self.scenario.name} "
            f"at t={now:.0f} s, {len(self._vehicles)} vehicles, until t={self.end_s:.0f} s"
        )
        status = await self._loop(stop, clock, state, planner)
        return await self._finish(status, clock.now_s, state)

    async def _bring_up(self, stop: asyncio.Event) -> dict[int, bool]:
        """Every vehicle into guided flight, concurrently; returns id -> was already flying.

        A vehicle that had to arm and take off is a real SITL or aircraft: its clock
        says nothing about mission time. One spawned airborne (uavplan-mock) flies on
        the mission clock from its boot.
        """
        reports: dict[int, StartupReport] = {}

        async def one(vid: int) -> None:
            reports[vid] = await self._strategies[vid].start()
            self._say(
                f"  vehicle {vid}: guided, planning with turn radius "
                f"{reports[vid].planner_turn_radius_m:.0f} m"
            )

        try:
            async with asyncio.timeout(self.options.startup_timeout_s), asyncio.TaskGroup() as tg:
                tasks = [tg.create_task(one(v), name=f"startup-{v}") for v in self._vehicles]

                async def watch_stop() -> None:
                    await stop.wait()
                    for t in tasks:
                        t.cancel()

                watcher = tg.create_task(watch_stop(), name="startup-stop")
                await asyncio.wait(tasks)
                watcher.cancel()
        except TimeoutError:
            late = sorted(set(self._vehicles) - set(reports))
            raise LinkError(
                f"vehicles {late} not in guided flight within "
                f"{self.options.startup_timeout_s:g} s of start-up"
            ) from None
        return {
            vid: all(st.step != "on-ground" for st in rep.steps) for vid, rep in reports.items()
        }

    def _readback_clocks(self, clock: MissionClock) -> None:
        """Map each vehicle's latest clock reading to mission time (also: when last heard)."""
        for vid, v in self._vehicles.items():
            tb = v.state.time_boot_ms
            if tb is not None:
                self._heard[vid] = clock.mission_time(vid, tb / 1000.0)

    def _liveness(self, now: float) -> dict[int, bool]:
        """Who is alive, judged on the mission clock the other vehicles keep advancing.

        A vehicle is lost once `heartbeat_timeout_s` of mission time has passed since
        its clock last advanced. A stall of the GCS or of a simulator stops every
        clock together and loses nobody; when every vehicle falls silent the mission
        clock stops and `_loop` ends the mission after a while of host time.
        """
        timeout = self.fleet.gcs.heartbeat_timeout_s
        return {vid: now - self._heard.get(vid, -math.inf) < timeout for vid in self._vehicles}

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
        alive = dict.fromkeys(self._vehicles, True)
        self._positions(clock)  # reports from start-up are not the mission's
        last_now, frozen_since = clock.now_s, time.monotonic()
        # Host seconds without any vehicle clock advancing after which the mission ends.
        silent_limit_s = max(10.0, 3.0 * self.fleet.gcs.heartbeat_timeout_s)
        replan_reason = "start"
        while not stop.is_set():
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(0.1):
                    await self._wakeup.wait()
            self._wakeup.clear()
            while not self.hub.events.empty():
                self._on_vehicle_event(self.hub.events.get_nowait())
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
                    silent = now - self._heard.get(vid, now)
                    record.add_event(now, kind, vehicle_id=vid, detail=f"silent {silent:.1f} s")
                    self._say(f"  t={now:7.1f} s  vehicle {vid} {kind}")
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
                self._plan(now, planner, state, samples)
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
        for vid, v in self._vehicles.items():
            st = v.state
            if not st.has_position:
                continue
            speed = st.groundspeed_mps if math.isfinite(st.groundspeed_mps) else 0.0
            sample = VehicleSample(
                vid,
                st.x_m,
                st.y_m,
                float(compass_deg_to_theta(st.course_deg)),
                speed,
                self._heard.get(vid, now),
                alive=alive[vid],
            )
            out[vid] = sample.extrapolated(now) if sample.alive else sample
        return out

    def _plan(
        self,
        now: float,
        planner: PlannerLike,
        state: MissionState,
        samples: dict[int, VehicleSample],
    ) -> None:
        record = self.record
        assert record is not None
        world = state.world([samples[v] for v in sorted(samples)])
        t0 = self._perf()
        result = planner.step(world)
        plan_ms = (self._perf() - t0) * 1000.0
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
        await self._exit_vehicles()
        record.add_event(now, "finish" if status == "finished" else "stop", detail=status)
        record.checkpoint(now)
        self._trace.flush()
        summary = self._summary()
        record.finish(status, summary)
        out = self.options.log_dir / SUMMARY_NAME
        out.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        self.summary = summary
        if self.options.figures:
            self._figures()
        self._say(f"uavplan-gcs: mission {status} at t={now:.0f} s; summary in {out}")
        return summary

    async def _exit_vehicles(self) -> None:
        zones = np.array(
            [(z.x_m, z.y_m, z.radius_m) for z in self.scenario.forbidden], dtype=np.float64
        ).reshape(-1, 3)

        def exit_circle(vid: int) -> LoiterCircle | None:
            s = self._vehicles[vid].state
            if not (math.isfinite(s.x_m) and math.isfinite(s.course_deg)):
                return None
            r = self._strategies[vid].planner_turn_radius_m
            margin = EXIT_LOITER_MARGIN_FRACTION * r
            if loiter_mode_is_clear(s.x_m, s.y_m, r, zones, margin):
                return None  # the autopilot's own LOITER here stays clear of every zone
            pose = (s.x_m, s.y_m, float(compass_deg_to_theta(s.course_deg)))
            return exit_loiter_circle(pose, r, zones, margin_m=margin)

        async def one(vid: int) -> None:
            try:
                async with asyncio.timeout(10.0):
                    await self._strategies[vid].shutdown(exit_circle(vid))
            except (LinkError, TimeoutError) as exc:
                log.warning("vehicle %d: end-of-mission mode not confirmed: %s", vid, exc)

        async with asyncio.TaskGroup() as tg:
            for vid, v in self._vehicles.items():
                if v.alive:
                    tg.create_task(one(vid))

    def _summary(self) -> dict[str, Any]:
        assert self.record is not None
        trace = self.options.log_dir / TRACE_NAME
        summary = summary_from_trace(trace, self.scenario, objective=self._objective)
        times = np.asarray(self.record.plan_times_ms(), dtype=np.float64)
        if times.size:
            summary["plan_time_ms"] = {
                "median": round(float(np.median(times)), 4),
                "p95": round(float(np.percentile(times, 95)), 4),
                "max": round(float(times.max()), 4),
            }
        summary["replans"] = int(times.size)
        return summary

    def _figures(self) -> None:
        try:
            from link.gcs_figures import draw_figures

            assert self.record is not None
            labels = {"lost": "lost UAV {v}", "rejoined": "UAV {v} back", "popup": "pop-up {t}"}
            events = [
                (e.t_s, labels[e.kind].format(v=e.vehicle_id, t=e.target_id))
                for e in self.record.events()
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

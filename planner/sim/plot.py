"""Figures of a simulated mission, like the paper's (Figures 5, 17; 7, 12, 14, 16).

- `paths.png`: the region to scale, forbidden zones (blue), targets (red, with
  ids), each UAV's flown path with its number at the start and the end; moving
  targets' tracks dashed.
- `information.png`: total instantaneous information (eq 7) against time, with
  the events marked.
- With events (pop-ups, losses) also `paths-before.png` / `paths-after.png`
  split at the first event, like the paper's Figures 26-29.

matplotlib is imported only when a figure is drawn, and only through the
object-oriented API on an Agg canvas (no pyplot, no global backend state).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from planner.scenario import Scenario
    from planner.sim.simulator import SimHistory, SimResult

UAV_COLOURS = ("tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive",
               "tab:cyan", "tab:gray", "black", "gold")  # fmt: skip


def _new_figure(width_in: float, height_in: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _draw_paths(ax: Any, scenario: Scenario, h: SimHistory, lo: int, hi: int) -> None:
    from matplotlib.patches import Circle, Rectangle

    r = scenario.region
    ax.add_patch(
        Rectangle((r.x_min_m, r.y_min_m), r.width_m, r.height_m, fill=False, ec="black", lw=1.0)
    )
    for z in scenario.forbidden:
        ax.add_patch(Circle((z.x_m, z.y_m), z.radius_m, color="tab:blue", alpha=0.45, lw=0))
        ax.text(z.x_m, z.y_m, f"F{z.id}", ha="center", va="center", fontsize=7, color="navy")
    for j, tid in enumerate(h.target_ids):
        active = h.target_active[lo:hi, j]
        if not active.any():
            continue
        xy = h.target_xy[lo:hi, j][active]
        radius = next(t.radius_m for t in scenario.targets if t.id == tid)
        if np.ptp(xy[:, 0]) > 1.0 or np.ptp(xy[:, 1]) > 1.0:
            ax.plot(xy[:, 0], xy[:, 1], ls="--", color="tab:red", lw=0.8, alpha=0.7)
        x, y = xy[-1]
        ax.add_patch(Circle((x, y), radius, color="tab:red", alpha=0.4, lw=0))
        ax.text(x, y, str(tid), ha="center", va="center", fontsize=8, weight="bold")
    for i, uid in enumerate(h.uav_ids):
        colour = UAV_COLOURS[i % len(UAV_COLOURS)]
        alive = h.uav_alive[lo:hi, i]
        if not alive.any():
            continue
        last = lo + int(np.flatnonzero(alive)[-1]) + 1
        xy = h.uav_xy[lo:last, i]
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=0.8, label=f"UAV {uid}")
        ax.plot(*xy[0], marker="o", color=colour, ms=4)
        ax.annotate(str(uid), xy[0], xytext=(3, 3), textcoords="offset points", color=colour)
        end_marker = "x" if last < hi or not h.uav_alive[hi - 1, i] else ">"
        ax.plot(*xy[-1], marker=end_marker, color=colour, ms=6)
        ax.annotate(
            str(uid),
            xy[-1],
            xytext=(3, -9),
            textcoords="offset points",
            color=colour,
            weight="bold",
        )
    pad = 0.03 * max(r.width_m, r.height_m)
    ax.set_xlim(r.x_min_m - pad, r.x_max_m + pad)
    ax.set_ylim(r.y_min_m - pad, r.y_max_m + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)


def plot_paths(
    scenario: Scenario,
    h: SimHistory,
    path: Path,
    t_from_s: float = 0.0,
    t_to_s: float | None = None,
) -> Path:
    """Draw the paths flown in [t_from_s, t_to_s] to scale and save a PNG."""
    lo = int(np.searchsorted(h.t_s, t_from_s - 1e-9))
    hi = len(h.t_s) if t_to_s is None else int(np.searchsorted(h.t_s, t_to_s + 1e-9))
    hi = max(hi, lo + 1)
    r = scenario.region
    width = 9.0
    height = max(3.5, min(12.0, width * r.height_m / r.width_m + 0.8))
    fig = _new_figure(width, height)
    ax = fig.add_subplot(1, 1, 1)
    _draw_paths(ax, scenario, h, lo, hi)
    ax.set_title(f"{scenario.name}: paths, t = {h.t_s[lo]:.0f} - {h.t_s[hi - 1]:.0f} s")
    fig.tight_layout()
    fig.savefig(path)
    return path


def plot_information(
    scenario: Scenario,
    h: SimHistory,
    path: Path,
    label: str = "",
    summary: dict[str, Any] | None = None,
) -> Path:
    """Total instantaneous information vs time (eq 7), events marked; save a PNG."""
    fig = _new_figure(9.0, 3.6)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(h.t_s, h.information, color="tab:blue", lw=0.8)
    grouped: dict[float, list[str]] = {}
    for t, what in h.events:
        grouped.setdefault(round(t, 1), []).append(what)
    top = float(np.max(h.information)) if len(h.information) else 1.0
    for t, whats in grouped.items():
        ax.axvline(t, color="tab:red", ls=":", lw=1.0)
        label_text = ", ".join(whats)
        ax.text(t, top, label_text, rotation=90, fontsize=7, va="top", ha="right", color="tab:red")
    title = f"{scenario.name}: total information"
    if label:
        title += f" ({label})"
    if summary is not None:
        title += f", mean {summary['mean_information']:.2f}"
    ax.set_title(title)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("information")
    ax.set_xlim(h.t_s[0], h.t_s[-1])
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    return path


def write_figures(scenario: Scenario, result: SimResult, out_dir: Path) -> list[Path]:
    """Write every figure of a run into out_dir (created); return the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    h = result.history
    objective = str(result.summary.get("objective", ""))
    written = [
        plot_paths(scenario, h, out_dir / "paths.png"),
        plot_information(scenario, h, out_dir / "information.png", objective, result.summary),
    ]
    if h.events:
        t_event = h.events[0][0]
        written.append(plot_paths(scenario, h, out_dir / "paths-before.png", 0.0, t_event))
        written.append(plot_paths(scenario, h, out_dir / "paths-after.png", t_event, None))
    return written

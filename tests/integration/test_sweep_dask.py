"""uavplan-sweep on real Dask processes over 127.0.0.1.

A real `dask scheduler` and two `dask worker` processes (free loopback ports,
no dashboards); `uavplan-sweep --scheduler` against them; rows compared with
`uavplan-sim` run directly on the same files. Faults: a worker killed with
SIGKILL mid-sweep, a mission that raises, SIGINT to the sweep (its own
LocalCluster) and a resume. Missions are short (120 s) so each test takes
seconds of work; waits are generous deadlines, never the thing asserted.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from sitl_mock.ports import free_base_port

pytestmark = [pytest.mark.integration, pytest.mark.slow]

BIN = Path(sys.executable).parent
DASK = BIN / "dask"
SWEEP = BIN / "uavplan-sweep"
SIM = BIN / "uavplan-sim"
GEN = BIN / "uavplan-scenarios"
DEADLINE_S = 300.0


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    env["DASK_DISTRIBUTED__WORKER__DAEMON"] = "False"
    return env


@dataclass
class Cluster:
    address: str
    scheduler: subprocess.Popen[bytes]
    workers: list[subprocess.Popen[bytes]] = field(default_factory=list)
    logs: list[Path] = field(default_factory=list)

    def stop(self) -> None:
        for p in [*self.workers, self.scheduler]:
            if p.poll() is None:
                p.terminate()
        for p in [*self.workers, self.scheduler]:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _wait_for(pred: Callable[[], bool], what: str, timeout_s: float = DEADLINE_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise TimeoutError(what)
        time.sleep(0.1)


def _n_workers(address: str) -> int:
    from distributed import Client

    with Client(address, timeout="20s") as c:
        return len(c.scheduler_info()["workers"])


@pytest.fixture
def dask_cluster(tmp_path: Path) -> Iterator[Callable[[int], Cluster]]:
    started: list[Cluster] = []

    def start(n_workers: int = 2) -> Cluster:
        port = free_base_port(1)
        address = f"tcp://127.0.0.1:{port}"
        log = tmp_path / f"scheduler-{port}.log"
        cmd = [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"]
        with log.open("wb") as err:
            sched = subprocess.Popen(
                cmd,
                stdout=subprocess.DEVNULL,
                stderr=err,
                env=_env(),
            )
        cluster = Cluster(address, sched, logs=[log])
        started.append(cluster)
        for i in range(n_workers):
            wlog = tmp_path / f"worker-{port}-{i}.log"
            cluster.logs.append(wlog)
            wcmd = [str(DASK), "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard"]
            with wlog.open("wb") as err:
                cluster.workers.append(
                    subprocess.Popen(
                        [*wcmd, "--host", "127.0.0.1", "--name", f"w{i}"],
                        stdout=subprocess.DEVNULL,
                        stderr=err,
                        env=_env(),
                    )
                )
        _wait_for(lambda: _try_workers(address) == n_workers, "dask workers never joined", 120.0)
        return cluster

    yield start
    for c in started:
        c.stop()


def _try_workers(address: str) -> int:
    try:
        return _n_workers(address)
    except OSError:
        return -1


def _rows(path: Path) -> list[dict[str, Any]]:
    try:
        return pq.read_table(path).to_pylist()
    except (OSError, ValueError):
        return []


def _sweep_file(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "sweep.yaml"
    p.write_text(body)
    return p


def _without_timing(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in summary.items() if k != "plan_time_ms"}


def test_sweep_on_a_real_cluster_matches_uavplan_sim(
    tmp_path: Path, dask_cluster: Callable[[int], Cluster]
) -> None:
    cluster = dask_cluster(2)
    missions = tmp_path / "missions"
    for fam in ("surveillance", "dynamic"):
        subprocess.run(
            [
                str(GEN),
                "generate",
                "--family",
                fam,
                "--count",
                "1",
                "--seed",
                "3",
                "--out",
                str(missions),
            ],
            check=True,
            capture_output=True,
        )
    raising = tmp_path / "raising.yaml"
    text = (missions / "dynamic-000003.yaml").read_text()
    raising.write_text(text.replace("name: dynamic-3", "name: raising") + "planner: {bogus: 1}\n")
    sweep = _sweep_file(
        tmp_path,
        "families: [surveillance, dynamic]\nseeds: [3]\nscenarios: [raising.yaml]\n"
        "objectives: [rate]\nduration_s: 120\n",
    )
    out = tmp_path / "r.parquet"
    proc = subprocess.run(
        [str(SWEEP), str(sweep), "--out", str(out), "--scheduler", cluster.address],
        capture_output=True,
        text=True,
        timeout=DEADLINE_S,
        env=_env(),
    )
    assert proc.returncode == 0, proc.stderr
    assert "3/3 runs" in proc.stderr  # the progress bar reached the end
    failed = [ln for ln in proc.stderr.splitlines() if "failed:" in ln]
    assert len(failed) == 1 and "raising" in failed[0] and "bogus" in failed[0]
    rows = _rows(out)
    assert len(rows) == 3 and len({r["run_id"] for r in rows}) == 3
    errors = [r for r in rows if r["status"] == "error"]
    assert len(errors) == 1 and errors[0]["scenario_file"].endswith("raising.yaml")
    assert "bogus" in errors[0]["error"] and errors[0]["mean_information"] is None
    ok = [r for r in rows if r["status"] == "ok"]
    assert len(ok) == 2 and {r["family"] for r in ok} == {"surveillance", "dynamic"}
    for r in ok:
        path = missions / f"{r['family']}-{r['mission_seed']:06d}.yaml"
        assert r["mission_id"] == _mission_id(path)  # the sweep flew this very file's text
        direct = subprocess.run(
            [
                str(SIM),
                str(path),
                "--duration",
                "120",
                "--objective",
                r["objective"],
                "--json",
                "-",
            ],
            capture_output=True,
            text=True,
            check=True,
            timeout=DEADLINE_S,
        )
        expected = json.loads(direct.stdout)
        got = json.loads(r["summary_json"])
        assert _without_timing(got) == _without_timing(expected)  # bit-identical values
        assert r["mean_information"] == expected["mean_information"]
        assert r["worker"].split(":")[1] in {str(w.pid) for w in cluster.workers}


def _mission_id(path: Path) -> str:
    from planner.sim.sweep_task import RunSpec

    return RunSpec(path.read_text(), "rate").mission_id


def test_a_worker_killed_mid_sweep_costs_no_row_and_duplicates_none(
    tmp_path: Path, dask_cluster: Callable[[int], Cluster]
) -> None:
    cluster = dask_cluster(2)
    sweep = _sweep_file(
        tmp_path, "families: [surveillance]\nseeds: 5\nobjectives: [paper, rate]\nduration_s: 120\n"
    )
    out = tmp_path / "r.parquet"
    proc = subprocess.Popen(
        [str(SWEEP), str(sweep), "--out", str(out), "--scheduler", cluster.address, "--batch", "1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    _wait_for(lambda: len(_rows(out)) >= 1 or proc.poll() is not None, "no row was written")
    assert proc.poll() is None, "the sweep ended before a worker could be killed"
    victim = cluster.workers[0]
    victim.send_signal(signal.SIGKILL)
    victim.wait(timeout=30)
    kept_before = len(_rows(out))
    _, stderr = proc.communicate(timeout=DEADLINE_S)
    assert proc.returncode == 0, stderr
    assert kept_before < 10
    rows = _rows(out)
    ids = [r["run_id"] for r in rows]
    assert len(ids) == 10 and len(set(ids)) == 10
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    survivor = str(cluster.workers[1].pid)
    assert any(r["worker"].endswith(f":{survivor}") for r in rows)


def test_ctrl_c_leaves_a_parquet_file_that_resumes(tmp_path: Path) -> None:
    sweep = _sweep_file(
        tmp_path, "families: [dynamic]\nseeds: 6\nobjectives: [paper, rate]\nduration_s: 120\n"
    )
    out = tmp_path / "r.parquet"
    args = [str(SWEEP), str(sweep), "--out", str(out), "--workers", "2", "--batch", "1"]
    proc = subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env()
    )
    _wait_for(lambda: len(_rows(out)) >= 1 or proc.poll() is not None, "no row was written")
    assert proc.poll() is None, "the sweep ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    first = _rows(out)
    assert 1 <= len(first) < 12
    again = subprocess.run(args, capture_output=True, text=True, timeout=DEADLINE_S, env=_env())
    assert again.returncode == 0, again.stderr
    assert f"resuming: {len(first)} of 12 runs" in again.stderr
    rows = _rows(out)
    assert len(rows) == 12 and len({r["run_id"] for r in rows}) == 12
    by_id = {r["run_id"]: r for r in rows}
    for r in first:  # kept as they were: never run again
        assert by_id[r["run_id"]]["wall_s"] == r["wall_s"]
        assert by_id[r["run_id"]]["worker"] == r["worker"]

"""examples/embed_planner.py runs as a user would run it, and plans what it says."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "embed_planner.py"


def test_the_example_uses_only_the_public_api() -> None:
    text = EXAMPLE.read_text("utf-8")
    imports = re.findall(r"^from (\S+) import|^import (\S+)", text, re.M)
    assert {a or b for a, b in imports} == {"planner"}
    assert len(text.splitlines()) <= 60


def test_embed_planner_prints_one_decision_per_uav() -> None:
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE)], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("UAV ")]
    assert [ln.split(":")[0] for ln in lines] == ["UAV 1", "UAV 2"]
    targets = set()
    for ln in lines:
        m = re.fullmatch(r"UAV \d: target (\d+), mode target, course (\d+\.\d) deg", ln)
        assert m, ln
        targets.add(int(m.group(1)))
        assert 0.0 <= float(m.group(2)) < 360.0
    # Two UAVs, three targets: the assignment sends them to two different targets.
    assert len(targets) == 2 and targets <= {1, 2, 3}
    assert proc.stdout.splitlines()[-1].startswith("events:")

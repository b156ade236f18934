"""Every code block in README.md, docs/*.md and configs/**/README.md is run or checked.

The convention (also in docs/README.md): a fenced block's info string says what it is.

- ```python: run as a script (`python -c`, from the repository's root); it must exit 0.
- ```yaml: loaded with the project's own loaders, chosen by content: a block with
  `uavs` is a scenario file (`planner.scenario.parse_scenario`), one with `vehicles`
  or `mission` a fleet file (`link.config.load_fleet`), one with `families`, `seeds`
  or `objectives` a sweep file (`planner.sim.sweep.load_sweep`). A block holding only
  some top-level keys of a scenario or a fleet file (a fragment) is merged over
  configs/scenarios/scenario-1.yaml or configs/fleet.yaml and the result loaded.
- ```json: parsed (`json.loads`).
- ```sh, ```bash, ```console (only its `$ ` lines): every command is checked: the
  uavplan programs' arguments parse with their real parsers, `make` targets exist in
  the Makefile, `python -m MODULE` modules exist, and the scripts, benchmarks and test
  files named exist. Other programs (git, sqlite3, ...) are not checked.
- ```text, or no info string: not run (usage synopses, output, diagrams).

Any other info string fails, naming the file and line, so a new kind of block gets
a rule here before it goes unchecked.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from importlib.util import find_spec, module_from_spec, spec_from_file_location
from pathlib import Path
from typing import Any

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
RUN = {"python"}
LOAD = {"yaml", "json"}
SHELL = {"sh", "bash", "console", "shell"}
NOT_RUN = {"", "text"}


@dataclass(frozen=True)
class Block:
    path: Path
    line: int
    """1-based line of the opening fence."""
    lang: str
    body: str

    @property
    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def doc_files() -> list[Path]:
    files = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    files += sorted((ROOT / "configs").rglob("README.md"))
    return [f for f in files if f.is_file()]


FENCE = re.compile(r"^(?P<indent> {0,3})(?P<fence>`{3,}|~{3,})(?P<info>[^`]*)$")


def blocks(path: Path) -> list[Block]:
    out: list[Block] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence, start = m.group("fence"), i
        lang = m.group("info").strip().split(" ")[0].lower()
        body: list[str] = []
        i += 1
        while i < len(lines) and not lines[i].strip().startswith(fence):
            body.append(lines[i])
            i += 1
        out.append(Block(path, start + 1, lang, "\n".join(body) + "\n"))
        i += 1
    return out


def all_blocks() -> list[Block]:
    return [b for f in doc_files() for b in blocks(f)]


def _cli_doc() -> Any:
    spec = spec_from_file_location("cli_doc", ROOT / "scripts" / "cli_doc.py")
    assert spec is not None and spec.loader is not None
    module = module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --- yaml -------------------------------------------------------------------------------

SCENARIO_KEYS = {
    "name",
    "duration_s",
    "step_s",
    "region",
    "origin",
    "uavs",
    "targets",
    "forbidden",
    "events",
    "planner",
}
FLEET_KEYS = {"mission", "origin", "gcs", "fence", "failsafe", "vehicles"}
SWEEP_KEYS = {"families", "seeds", "objectives", "scenarios"}


def load_yaml_block(block: Block, tmp: Path) -> str:
    """Load the block with the loader its content calls for; returns which one."""
    from link.config import load_fleet
    from planner.scenario import parse_scenario
    from planner.sim.sweep import load_sweep

    raw = yaml.safe_load(block.body)
    assert isinstance(raw, dict), f"{block.where}: a yaml block must be a mapping"
    keys = set(raw)
    if "uavs" in keys or (keys <= SCENARIO_KEYS and not keys <= FLEET_KEYS):
        if "uavs" not in keys:
            base = yaml.safe_load((ROOT / "configs/scenarios/scenario-1.yaml").read_text())
            raw = {**base, **raw}
        parse_scenario(yaml.safe_dump(raw), block.where)
        return "scenario"
    if keys & SWEEP_KEYS:
        sweep = tmp / "sweep.yaml"
        sweep.write_text(block.body, encoding="utf-8")
        load_sweep(str(sweep))
        return "sweep"
    if keys <= FLEET_KEYS:
        if "vehicles" not in keys or "mission" not in keys:
            base = yaml.safe_load((ROOT / "configs/fleet.yaml").read_text())
            raw = {**base, **raw}
        (tmp / "scenarios").symlink_to(ROOT / "configs" / "scenarios")
        fleet = tmp / "fleet.yaml"
        fleet.write_text(yaml.safe_dump(raw), encoding="utf-8")
        load_fleet(fleet)
        return "fleet"
    raise AssertionError(
        f"{block.where}: a yaml block that is no scenario, fleet or sweep file "
        f"(keys {sorted(keys)}); label it text"
    )


# --- shell ------------------------------------------------------------------------------

ENV = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*=")
SEPARATORS = {"&&", "||", "|", ";", "&"}


def shell_commands(block: Block) -> list[list[str]]:
    text = block.body
    if block.lang == "console":
        text = "\n".join(ln[2:] for ln in text.splitlines() if ln.startswith("$ "))
    text = text.replace("\\\n", " ")
    commands: list[list[str]] = []
    for line in text.splitlines():
        lexer = shlex.shlex(line, posix=True, punctuation_chars=";&|")
        lexer.whitespace_split = True
        lexer.commenters = "#"
        current: list[str] = []
        for tok in lexer:
            if tok in SEPARATORS:
                commands.append(current)
                current = []
            else:
                current.append(tok)
        commands.append(current)
    out = []
    for cmd in commands:
        while cmd and ENV.match(cmd[0]):
            cmd = cmd[1:]
        if cmd:
            out.append(cmd)
    return out


def _make_targets() -> set[str]:
    text = (ROOT / "Makefile").read_text(encoding="utf-8")
    return set(re.findall(r"^([A-Za-z][\w-]*)\s*:(?!=)", text, re.M))


def _exists(word: str) -> bool:
    return word.startswith("/") or "..." in word or (ROOT / word).exists()


def check_command(cmd: list[str], where: str, parsers: Any) -> None:
    prog = Path(cmd[0]).name if cmd[0].startswith((".venv/bin/", "./.venv/bin/")) else cmd[0]
    args = cmd[1:]
    if prog.startswith("uavplan-"):
        name = prog
        if prog == "uavplan-sweep" and args[:1] == ["report"]:
            name, args = "uavplan-sweep report", args[1:]
        assert name in parsers.PARSERS, f"{where}: no program {prog}"
        if "--help" in args or "-h" in args:
            return
        parser = parsers.parser_for(name)
        try:
            parser.parse_args(args)
        except (Exception, SystemExit) as exc:
            raise AssertionError(f"{where}: {' '.join(cmd)}: {exc}") from None
    elif prog == "make":
        missing = [
            t for t in args if "=" not in t and not t.startswith("-") and t not in _make_targets()
        ]
        assert not missing, f"{where}: no make target {missing}"
    elif prog in ("python", "python3") or prog.startswith("python3."):
        if args[:1] == ["-m"]:
            module = args[1]
            assert find_spec(module) is not None, f"{where}: no module {module}"
            if module == "pytest":
                paths = [a.split("::")[0] for a in args[2:] if a.startswith("tests")]
                assert all(_exists(p) for p in paths), f"{where}: no test file in {paths}"
        elif args and args[0].endswith(".py"):
            assert _exists(args[0]), f"{where}: no file {args[0]}"
    elif cmd[0].startswith(("scripts/", "benchmarks/", "./scripts/", "examples/")):
        assert _exists(cmd[0]), f"{where}: no file {cmd[0]}"


# --- the tests --------------------------------------------------------------------------


def _ids(bs: list[Block]) -> list[str]:
    return [f"{b.where}-{b.lang or 'plain'}" for b in bs]


BLOCKS = all_blocks()


def test_docs_hold_blocks_of_every_tested_kind() -> None:
    langs = {b.lang for b in BLOCKS}
    assert {"python", "yaml", "sh"} <= langs, langs


@pytest.mark.parametrize("block", BLOCKS, ids=_ids(BLOCKS))
def test_every_block_has_a_known_kind(block: Block) -> None:
    known = RUN | LOAD | SHELL | NOT_RUN
    assert block.lang in known, (
        f"{block.where}: ```{block.lang} is not a known kind of block: use one of "
        f"{sorted(known - {''})} (text for a block that is not run; see docs/README.md)"
    )


PY = [b for b in BLOCKS if b.lang in RUN]


@pytest.mark.parametrize("block", PY, ids=_ids(PY))
def test_python_blocks_run(block: Block) -> None:
    env = dict(os.environ, UAVPLAN_NO_JIT=os.environ.get("UAVPLAN_NO_JIT", ""))
    proc = subprocess.run(
        [sys.executable, "-c", block.body],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, f"{block.where}:\n{proc.stderr[-2000:]}"


YAML = [b for b in BLOCKS if b.lang == "yaml"]


@pytest.mark.parametrize("block", YAML, ids=_ids(YAML))
def test_yaml_blocks_load(block: Block, tmp_path: Path) -> None:
    load_yaml_block(block, tmp_path)


JSON = [b for b in BLOCKS if b.lang == "json"]


@pytest.mark.parametrize("block", JSON, ids=_ids(JSON))
def test_json_blocks_parse(block: Block) -> None:
    json.loads(block.body)


SH = [b for b in BLOCKS if b.lang in SHELL]


@pytest.mark.parametrize("block", SH, ids=_ids(SH))
def test_shell_commands_exist_and_parse(block: Block) -> None:
    parsers = _cli_doc()
    commands = shell_commands(block)
    assert commands, f"{block.where}: a shell block with no command"
    for cmd in commands:
        check_command(cmd, block.where, parsers)


# --- the checks themselves fail where they should ---------------------------------------


def _block(lang: str, body: str) -> Block:
    return Block(ROOT / "docs" / "planted.md", 1, lang, body)


def test_a_bad_flag_in_a_shell_block_fails() -> None:
    parsers = _cli_doc()
    (cmd,) = shell_commands(_block("sh", "uavplan-sim s.yaml --no-such-flag  # x\n"))
    with pytest.raises(AssertionError, match="no-such-flag"):
        check_command(cmd, "planted", parsers)
    (ok,) = shell_commands(_block("sh", "UAVPLAN_NO_JIT=1 .venv/bin/uavplan-sim s.yaml --json -\n"))
    check_command(ok, "planted", parsers)


def test_console_blocks_check_only_prompt_lines() -> None:
    b = _block("console", "$ make demo\nuavplan-sim: not a command, output\n$ make nonesuch\n")
    assert shell_commands(b) == [["make", "demo"], ["make", "nonesuch"]]
    with pytest.raises(AssertionError, match="nonesuch"):
        check_command(["make", "nonesuch"], "planted", _cli_doc())


def test_a_broken_scenario_block_fails(tmp_path: Path) -> None:
    from planner.errors import ScenarioError

    text = (ROOT / "configs/scenarios/scenario-1.yaml").read_text(encoding="utf-8")
    assert load_yaml_block(_block("yaml", text), tmp_path) == "scenario"
    with pytest.raises(ScenarioError, match="radius_m"):
        load_yaml_block(_block("yaml", text.replace("radius_m: 300", "radius_m: -3", 1)), tmp_path)


def test_a_broken_fleet_fragment_fails(tmp_path: Path) -> None:
    from link.errors import ConfigError

    with pytest.raises(ConfigError, match="long_action"):
        load_yaml_block(_block("yaml", "failsafe: {long_action: continue}\n"), tmp_path)


def test_the_summary_example_has_every_key_of_a_real_summary() -> None:
    (example,) = [json.loads(b.body) for b in JSON if '"mean_information"' in b.body]
    golden = json.loads(
        (ROOT / "tests/scenarios/golden/scenario-1__paper.json").read_text(encoding="utf-8")
    )
    assert set(example) == set(golden) | {"plan_time_ms"}
    assert set(example["per_target"]["1"]) == set(golden["per_target"]["1"])
    # The example is that run's summary (all but the host timings).
    assert {k: v for k, v in example.items() if k != "plan_time_ms"} == golden

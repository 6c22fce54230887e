"""Every benchmark runs, at its smallest size, as a user runs it (a fresh process from the
project root): a benchmark whose interface rotted fails here, not months later in a user's
hands (issue 27: `full_run_bench.py --quick` ended in an AttributeError after
`episode_bench.replay` changed). The figures are not checked: a benchmark measures, it does
not gate; each must only run to its end and print its ratio line."""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import ROOT

pytestmark = pytest.mark.slow

PY = sys.executable


def _bench(command: str, *paths: Path, timeout: float = 600) -> str:
    """`python COMMAND PATHS...` from the project root (COMMAND split as a shell would);
    its stdout, after checking it ended well."""
    args = [*shlex.split(command), *map(str, paths)]
    env = {**os.environ, "PYTHONPATH": str(ROOT / "benchmarks")}
    proc = subprocess.run(
        [PY, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert proc.returncode == 0, f"{args[0]} failed ({proc.returncode}):\n{proc.stderr[-4000:]}"
    assert "Traceback" not in proc.stderr, proc.stderr[-4000:]
    return proc.stdout


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real two-evaluation learning run, for the benchmarks that read one."""
    out = tmp_path_factory.mktemp("bench") / "run"
    learn = "learn tasks/peg_in_hole.sk --evaluations 2 --worlds 1 --episode 2 --workers 1"
    proc = subprocess.run(
        [PY, "-m", "skilang", *shlex.split(learn), "--quiet", "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    return out


def test_blocksworld_gen() -> None:
    out = _bench("benchmarks/blocksworld_gen.py 4 --seed 1")
    assert "goal" in out and "b4" in out


def test_check_bench() -> None:
    out = _bench("benchmarks/check_bench.py --sizes 200 --chain 50 --runs 1 --compile 200")
    assert "200" in out


def test_compile_bench() -> None:
    out = _bench("benchmarks/compile_bench.py --runs 1")
    assert "peg_in_hole" in out or "compile" in out


def test_planner_bench(tmp_path: Path) -> None:
    rows = tmp_path / "rows.json"
    out = _bench(
        "benchmarks/planner_bench.py --sizes 4 --seeds 0 --small-seeds '' --lama-limit 2 "
        "--opt-limit 5 --json",
        rows,
    )
    assert rows.is_file(), out


def test_lsp_bench(tmp_path: Path) -> None:
    figures = tmp_path / "lsp.json"
    out = _bench("benchmarks/lsp_bench.py --keys 3 --warmup 1 --json", figures)
    assert figures.is_file(), out


def test_episode_bench() -> None:
    out = _bench("benchmarks/episode_bench.py --seconds 1 --repeat 1")
    assert "ratio ours / mj_step" in out


def test_full_run_bench(tmp_path: Path) -> None:
    out = _bench(
        "benchmarks/full_run_bench.py --evaluations 2 --worlds 1 --episode 1 --replay 1 "
        "--workers 1 --out",
        tmp_path / "run",
    )
    assert "ratio wall / bound" in out


def test_learning_bench(tmp_path: Path) -> None:
    out = _bench("benchmarks/learning_bench.py --evaluations 3 --worlds 1 --out", tmp_path / "run")
    assert "optimizer" in out.lower()


def test_optimizer_bench(tmp_path: Path) -> None:
    command = (
        "benchmarks/optimizer_bench.py --tasks peg_in_hole --optimizers random --seeds 0 "
        "--evaluations 3 --worlds 1 --workers 1 --initial 2"
    )
    _bench(f"{command} --out", tmp_path)
    out = _bench(f"{command} --report --out", tmp_path)
    assert "peg_in_hole" in out


def test_budget_bench(tmp_path: Path) -> None:
    command = (
        "benchmarks/budget_bench.py --tasks peg_in_hole --seeds 0 --evaluations 2 --worlds 2 "
        "--race 3 --validate 2 --episode 2 --optimizer random --workers 1"
    )
    _bench(f"{command} --out", tmp_path)
    # a run the benchmark was killed in is resumed, not refused for its existing folder
    (tmp_path / "peg_in_hole" / "plain-0" / "summary.json").unlink()
    _bench(f"{command} --out", tmp_path)
    assert (tmp_path / "peg_in_hole" / "plain-0" / "summary.json").exists()
    out = _bench(f"{command} --report --out", tmp_path)
    assert "peg_in_hole" in out and "raced" in out


def test_controller_bench() -> None:
    out = _bench("-m skilang.runtime.control.bench --scale 0.1")
    assert "us" in out or "µs" in out


@pytest.mark.skipif(
    shutil.which("chromium") is None or shutil.which("chromedriver") is None,
    reason="needs Debian's chromium and chromium-driver (apt-get install chromium chromium-driver)",
)
def test_console_bench(quick_run: Path) -> None:
    out = _bench("benchmarks/console_bench.py --repeat 1 --scale 50 --run", quick_run)
    assert "ratio" in out.lower()


def test_validated_hypervolume_compares_two_experiments() -> None:
    """docs/experiments/validated_hypervolume.py over the committed paper records: compared
    with themselves (the same figures on both sides), and the unraced ones with the raced."""
    records = ROOT / "docs" / "results" / "paper" / "peg_in_hole"
    unraced = ROOT / "docs" / "results" / "paper-unraced" / "peg_in_hole"
    out = _bench(
        "docs/experiments/validated_hypervolume.py --names a b", records, records, timeout=120
    )
    a, b = (line for line in out.splitlines() if line.startswith(("a:", "b:")))
    assert a.removeprefix("a:") == b.removeprefix("b:") and "10 runs" in a
    out = _bench(
        "docs/experiments/validated_hypervolume.py --names unraced raced",
        unraced,
        records,
        timeout=120,
    )
    both = [line for line in out.splitlines() if line.startswith(("unraced:", "raced:"))]
    assert len(both) == 2 and all("10 runs" in line for line in both), out


def test_results_tables_rebuild_the_pages_tables_from_the_records() -> None:
    """docs/experiments/results_tables.py over the committed peg records: every run a row, the
    chosen solutions with their parameters in the task's declared units."""
    records = ROOT / "docs" / "results" / "paper" / "peg_in_hole"
    out = _bench("docs/experiments/results_tables.py", records, timeout=120)
    runs = json.loads((records / "results.json").read_text())["front_sizes"]
    assert f"Front sizes {', '.join(map(str, runs))}" in out
    assert "peg_insertion.radius (mm)" in out
    assert sum(line.startswith("| run-") for line in out.splitlines()) == len(runs)

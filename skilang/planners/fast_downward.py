"""Fast Downward, run from the installed `up-fast-downward` package.

The package is found through its import spec without importing it (importing needs
unified-planning). Its `fast-downward.py` driver would start Python twice (driver, then
translator); this adapter runs the two components itself instead, from the same package: the
translator (`python -S -m fast_downward.translate`, the package's bundled copy) and the search
binary `downward`. Each call gets its own temporary folder (the translator writes `output.sas`
into its working folder).

Searches (`SearchMode`; docs/planning.md has the measurements behind them):

- `iterated` (the default): six phases in three search processes.
  - Phase 1: LAMA 2011's lazy greedy search (the same search as `--alias lama-first`), which
    is complete: it finds a plan or proves that none exists.
  - Phase 2: the `optimal` search below within a small memory budget (`optimal_memory_mb` on
    top of what the greedy search needed). On a small task it finishes within it and its plan,
    an optimal one, is the result. Otherwise it stops when the budget is spent (~0.25 s).
  - Phases 3-6: LAMA 2011's lazy weighted A* with w = 5, 3, 2, 1, each run to its first plan,
    within a larger budget (`improve_memory_mb`); the shortest plan of phases 1 and 3-6 is the
    result. `pass_bound=false`: a phase bounded by the previous plan's cost has to exhaust the
    bounded space whenever no cheaper plan exists, which took minutes and gigabytes on 12
    blocks. Where the budget runs out, the best plan so far is the result.
  Memory use, unlike time, is the same on every run and every machine whatever its speed or
  load, so the plan is too. Nothing here depends on the clock unless `timeout_s` is given.
- `optimal`: A* with the admissible landmark heuristic of `--alias seq-opt-bjolp` (on the
  blocks-world benchmark it proved optimality 2-4x faster than `seq-opt-lmcut`).
- `first`: only the greedy search (fastest, longer plans).

A time limit (`timeout_s`) is never applied silently: where it cuts phases 2-6 of
`iterated`, the plan found before the cut is returned with a `SearchCut` note that names the
phase (the caller reports it as a warning, W105, since that plan depends on the machine's
speed); where it cuts the greedy search or the `optimal` search, there is no plan and the error
is E803.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, ClassVar

from skilang.model import TaskModel
from skilang.pddl import PddlTask, emit_pddl, parse_plan_text, plan_from_actions
from skilang.plan import Plan
from skilang.planners import fd_install
from skilang.planners.base import (
    PlanningError,
    SearchCut,
    SearchMode,
    check_timeout,
    timed_out,
    unsolvable,
)
from skilang.planners.fd_install import Installation, WarmTranslator

NAME = "fast-downward"
LABEL = "Fast Downward"

# LAMA 2011's heuristics for unit-cost tasks (driver/aliases.py, `_get_lama(pref=false)`).
_LAMA_LET = "let(hlm,landmark_sum(lm_reasonable_orders_hps(lm_rhw()),pref=false),let(hff,ff(),{}))"
#: The greedy phase: for unit-cost tasks (every skilang task) the same search as lama-first.
GREEDY_SEARCH = _LAMA_LET.format("lazy_greedy([hff,hlm],preferred=[hff,hlm])")
#: The improvement phases' weights, in order (LAMA 2011's sequence after its greedy search).
WEIGHTS = (5, 3, 2, 1)
IMPROVE_SEARCH = _LAMA_LET.format(
    "iterated(["
    + ",".join(f"lazy_wastar([hff,hlm],preferred=[hff,hlm],w={w})" for w in WEIGHTS)
    + "],pass_bound=false,repeat_last=false)"
)
#: `--alias seq-opt-bjolp`: A* with admissible landmark cost partitioning.
OPTIMAL_SEARCH = (
    "let(lmc,landmark_cost_partitioning(lm_reasonable_orders_hps(lm_merged([lm_rhw(),"
    "lm_hm(m=1)]))),astar(lmc,lazy_evaluator=lmc))"
)

#: What the A* phase of `iterated` may use on top of the greedy search's peak (MiB of address
#: space): enough to prove the optimum of every 8-block and most 10-block instances of the
#: benchmark, and spent in about 0.25 s where it is not enough (12 blocks and more).
OPTIMAL_MEMORY_MB = 4
#: What the weighted phases may use on top of the greedy search's peak (MiB of address space):
#: on the benchmark's hardest 20-block instances that is about 13 s of search; every 12-block
#: instance finishes well within it.
IMPROVE_MEMORY_MB = 128

# Exit codes (driver/returncodes.py).
_SOLVED = 0
_TRANSLATE_UNSOLVABLE = 10
_SEARCH_UNSOLVABLE = 11
_SEARCH_UNSOLVED_INCOMPLETE = 12
_SEARCH_OUT_OF_MEMORY = 22
_OUT_OF_MEMORY = {20, _SEARCH_OUT_OF_MEMORY}
_OUT_OF_TIME = {21, 23, 24}
_INPUT_ERRORS = {31: "the translator could not read the PDDL", 33: "bad search input"}

_TAIL_LINES = 12
_PEAK = re.compile(r"^Peak memory: (\d+) KB$", re.M)
_PHASE_START = "Conducting lazy best first search"


def locate() -> Installation:
    """The bundled translator and search binary (PlanningError E803 if missing)."""
    try:
        return fd_install.locate()
    except fd_install.MissingPlanner as err:
        raise PlanningError("E803", str(err)) from err


def _tail(text: str) -> str:
    lines = [line for line in text.splitlines() if line.strip()]
    return "\n".join(lines[-_TAIL_LINES:])


@dataclass
class _Run:
    returncode: int
    output: str
    cut: bool = False  # the time limit killed it


def _run(
    cmd: list[str],
    cwd: str,
    deadline: float | None,
    *,
    stdin: IO[str] | None = None,
    env: dict[str, str] | None = None,
    preexec_fn: Callable[[], None] | None = None,
) -> _Run:
    """Runs `cmd` until it exits or `deadline` (monotonic seconds; None: no limit) passes."""
    remaining = None if deadline is None else deadline - time.monotonic()
    if remaining is not None and remaining <= 0:
        return _Run(-1, "", cut=True)
    try:
        proc = subprocess.run(
            cmd,
            cwd=cwd,
            stdin=stdin,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            errors="replace",
            timeout=remaining,
            check=False,
            env=env,
            preexec_fn=preexec_fn,
        )
    except subprocess.TimeoutExpired as err:
        out = err.output
        text = out.decode(errors="replace") if isinstance(out, bytes) else out or ""
        return _Run(-1, text, cut=True)
    return _Run(proc.returncode, proc.stdout or "")


def _failure(component: str, run: _Run, timeout_s: float | None) -> PlanningError:
    """E803 for an exit code that is neither a plan nor a proof."""
    code = run.returncode
    if run.cut or code in _OUT_OF_TIME:
        return timed_out(LABEL, timeout_s)
    if code in _OUT_OF_MEMORY:
        what = f"{LABEL}'s {component} ran out of memory"
    elif code == _SEARCH_UNSOLVED_INCOMPLETE:
        what = (
            f"{LABEL}'s search stopped without a plan and without proving that none exists "
            "(incomplete search)"
        )
    elif code in _INPUT_ERRORS:
        what = f"{LABEL} failed: {_INPUT_ERRORS[code]} (exit code {code})"
    elif code < 0:
        what = f"{LABEL}'s {component} was killed by signal {-code}"
    else:
        what = f"{LABEL}'s {component} failed (exit code {code})"
    tail = _tail(run.output)
    return PlanningError("E803", f"{what}\n{tail}" if tail else what)


#: Whether a child's address space can be capped (`resource` exists on POSIX systems only;
#: elsewhere the weighted phases run uncapped and the A* phase, which needs the cap, is skipped).
CAN_CAP_MEMORY = os.name == "posix"


def _memory_cap(limit_bytes: int) -> Callable[[], None] | None:
    """A `preexec_fn` that caps the child's address space (None unless CAN_CAP_MEMORY)."""
    if not CAN_CAP_MEMORY:
        return None
    import resource

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))

    return cap


def _plans(tmp: str) -> list[str]:
    """The texts of the plan files a search wrote (`sas_plan`, or `sas_plan.1`, `.2`, ... for
    an iterated search), in the order they were found."""
    files = sorted(Path(tmp).glob("sas_plan.*"), key=lambda p: int(p.suffix[1:]))
    single = Path(tmp, "sas_plan")
    paths = ([single] if single.is_file() else []) + files
    return [p.read_text(encoding="utf-8") for p in paths]


def _cost(plan_text: str) -> int:
    return len(parse_plan_text(plan_text))


@dataclass(frozen=True)
class FastDownward:
    """The Fast Downward adapter. `search`: see `SearchMode` and the module's docstring;
    `optimal_memory_mb` and `improve_memory_mb`: the memory budgets (MiB) of `iterated`'s A*
    phase (0 leaves it out) and of its weighted phases. The entry point `fast-downward` of the
    group `skilang.planners`."""

    description: ClassVar[str] = (
        "Fast Downward (up-fast-downward), run as its translator and search binary"
    )
    search: SearchMode = "iterated"
    optimal_memory_mb: int = OPTIMAL_MEMORY_MB
    improve_memory_mb: int = IMPROVE_MEMORY_MB
    name: str = NAME

    def prepare(self) -> WarmTranslator | None:
        """Starts the translator ahead of time (see `fd_install.WarmTranslator`); pass the
        result to `solve(..., prepared=...)`, which closes it."""
        return fd_install.start_translator()

    def solve(
        self,
        task: TaskModel,
        pddl: PddlTask | None = None,
        *,
        timeout_s: float | None = None,
        prepared: WarmTranslator | None = None,
        notes: list[SearchCut] | None = None,
    ) -> Plan:
        """A plan for `task`; PlanningError E802 when Fast Downward proves there is none, E803
        when it fails or `timeout_s` seconds (translation and search; None: no limit) pass
        before it has a plan. A cut after the first plan appends a `SearchCut` to `notes`."""
        try:
            check_timeout(timeout_s)
            deadline = None if timeout_s is None else time.monotonic() + timeout_s
            pddl = pddl or emit_pddl(task)
            install = locate()
            with tempfile.TemporaryDirectory(prefix="skilang-fd-") as tmp:
                Path(tmp, "domain.pddl").write_text(pddl.domain, encoding="utf-8")
                Path(tmp, "problem.pddl").write_text(pddl.problem, encoding="utf-8")
                self._translate(install, tmp, deadline, timeout_s, task, prepared)
                text = self._search(install, tmp, deadline, timeout_s, task, notes)
        finally:
            if prepared is not None:
                prepared.close()
        return plan_from_actions(parse_plan_text(text), task, pddl, self.name)

    def _translate(
        self,
        install: Installation,
        tmp: str,
        deadline: float | None,
        timeout_s: float | None,
        task: TaskModel,
        prepared: WarmTranslator | None = None,
    ) -> None:
        if prepared is not None and not prepared.used and prepared.proc.poll() is None:
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                raise timed_out(LABEL, timeout_s)
            try:
                run = _Run(*prepared.run(tmp, remaining))
            except subprocess.TimeoutExpired as err:
                raise timed_out(LABEL, timeout_s) from err
        else:
            # -S: the translator needs only the standard library; skipping site saves ~20 ms.
            cmd = [sys.executable, "-S", "-m", "fast_downward.translate"]
            cmd += ["domain.pddl", "problem.pddl", "--sas-file", "output.sas"]
            run = _run(cmd, tmp, deadline, env=fd_install.translator_env(install))
        if run.returncode == _TRANSLATE_UNSOLVABLE:
            raise unsolvable(task, LABEL)
        if run.returncode != _SOLVED:
            raise _failure("translator", run, timeout_s)

    def _downward(
        self,
        install: Installation,
        tmp: str,
        config: str,
        deadline: float | None,
        memory_bytes: int | None = None,
    ) -> _Run:
        for old in Path(tmp).glob("sas_plan*"):
            old.unlink()
        cmd = [str(install.search_binary), "--search", config, "--internal-plan-file", "sas_plan"]
        cap = None if memory_bytes is None else _memory_cap(memory_bytes)
        with open(Path(tmp, "output.sas"), encoding="utf-8") as sas:
            return _run(cmd, tmp, deadline, stdin=sas, preexec_fn=cap)

    def _solved(self, run: _Run, tmp: str, task: TaskModel, timeout_s: float | None) -> str:
        """The plan of a search that had to find one (greedy or optimal)."""
        if run.returncode == _SOLVED:
            plans = _plans(tmp)
            if not plans:
                raise PlanningError("E803", f"{LABEL} reported a plan but wrote none")
            return plans[-1]
        if run.returncode == _SEARCH_UNSOLVABLE:
            raise unsolvable(task, LABEL)
        raise _failure("search", run, timeout_s)

    def _search(
        self,
        install: Installation,
        tmp: str,
        deadline: float | None,
        timeout_s: float | None,
        task: TaskModel,
        notes: list[SearchCut] | None,
    ) -> str:
        """The plan file's text of the configured search."""
        if self.search == "optimal":
            return self._solved(
                self._downward(install, tmp, OPTIMAL_SEARCH, deadline), tmp, task, timeout_s
            )
        first = self._downward(install, tmp, GREEDY_SEARCH, deadline)
        best = self._solved(first, tmp, task, timeout_s)
        if self.search == "first" or _cost(best) <= 1:
            return best
        match = _PEAK.search(first.output)
        # Without the greedy search's peak (or a way to cap memory) the A* phase would have no
        # bound at all: it is left out there and the weighted phases run as they would anyway.
        base = int(match.group(1)) * 1024 if match else None
        if base is not None and CAN_CAP_MEMORY and self.optimal_memory_mb > 0:
            run = self._downward(
                install, tmp, OPTIMAL_SEARCH, deadline, base + (self.optimal_memory_mb << 20)
            )
            if run.returncode == _SOLVED:
                return self._solved(run, tmp, task, timeout_s)  # optimal: nothing can beat it
            if run.cut:
                self._note_cut(notes, timeout_s, "A* (phase 2 of 6)", best)
                return best
            if run.returncode != _SEARCH_OUT_OF_MEMORY:
                raise _failure("search", run, timeout_s)
        run = self._downward(
            install, tmp, IMPROVE_SEARCH, deadline, (base or 0) + (self.improve_memory_mb << 20)
        )
        plans = _plans(tmp)
        if plans:
            better = min(plans, key=_cost)
            if _cost(better) < _cost(best):
                best = better
        finished = run.returncode in (_SOLVED, _SEARCH_UNSOLVED_INCOMPLETE)
        if run.cut:
            phase = min(max(1, run.output.count(_PHASE_START)), len(WEIGHTS))
            where = f"weighted A* with w={WEIGHTS[phase - 1]} (phase {phase + 2} of 6)"
            self._note_cut(notes, timeout_s, where, best)
        elif not finished and run.returncode != _SEARCH_OUT_OF_MEMORY:
            raise _failure("search", run, timeout_s)
        return best

    @staticmethod
    def _note_cut(
        notes: list[SearchCut] | None, timeout_s: float | None, phase: str, best: str
    ) -> None:
        if notes is not None:
            notes.append(
                SearchCut(planner=LABEL, timeout_s=timeout_s or 0.0, phase=phase, cost=_cost(best))
            )

"""Fast Downward, run from the installed `up-fast-downward` package.

The package is found through its import spec without importing it (importing needs
unified-planning). Its `fast-downward.py` driver would start Python twice (driver, then
translator); this adapter runs the two components itself instead, from the same package: the
translator (`python -S -m fast_downward.translate`, the package's bundled copy) and the search
binary `downward`. Each call gets its own temporary folder (the translator writes `output.sas`
into its working folder).

Search, in the default `auto` mode: A* with the LM-cut heuristic (optimal plans) within a
budget, then, if that ran out, LAMA's first iteration (`--alias lama-first`, greedy, fast) with
the rest of the time limit. For the example tasks the optimal search takes about as long as
lama-first (~10 ms), while lama-first's plans are longer (18 steps instead of 15 for
`tasks/peg_sorting.sk`).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from skilang.model import TaskModel
from skilang.pddl import PddlTask, emit_pddl, parse_plan_text, plan_from_actions
from skilang.plan import Plan
from skilang.planners import fd_install
from skilang.planners.base import (
    DEFAULT_TIMEOUT_S,
    PlanningError,
    SearchMode,
    timed_out,
    unsolvable,
)
from skilang.planners.fd_install import Installation, WarmTranslator

NAME = "fast-downward"
LABEL = "Fast Downward"


def optimal_search(max_time_s: float | None = None) -> str:
    """A* with LM-cut (optimal for unit-cost tasks), stopping after `max_time_s` if given."""
    return "astar(lmcut())" if max_time_s is None else f"astar(lmcut(),max_time={max_time_s:.3f})"


#: The search of Fast Downward's `lama-first` alias (driver/aliases.py).
LAMA_FIRST_SEARCH = (
    "let(hlm, eval_modify_costs(landmark_sum(lm_factory=lm_reasonable_orders_hps(lm_rhw()),"
    "pref=false),cost_type=one),let(hff, eval_modify_costs(ff(),cost_type=one),"
    "lazy_greedy([hff,hlm],preferred=[hff,hlm],cost_type=one,reopen_closed=false)))"
)

# Exit codes (driver/returncodes.py).
_SOLVED = 0
_TRANSLATE_UNSOLVABLE = 10
_SEARCH_UNSOLVABLE = 11
_SEARCH_UNSOLVED_INCOMPLETE = 12
_OUT_OF_MEMORY = {20, 22}
_OUT_OF_TIME = {21, 23, 24}
_GAVE_UP = _OUT_OF_MEMORY | _OUT_OF_TIME
_INPUT_ERRORS = {31: "the translator could not read the PDDL", 33: "bad search input"}

_TAIL_LINES = 12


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


def _run(cmd: list[str], cwd: str, deadline: float, timeout_s: float, **kwargs: object) -> _Run:
    remaining = deadline - time.monotonic()
    if remaining <= 0:
        raise timed_out(LABEL, timeout_s)
    try:
        proc = subprocess.run(
            cmd,
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            errors="replace",
            timeout=remaining,
            check=False,
            **kwargs,  # type: ignore[arg-type]
        )
    except subprocess.TimeoutExpired as err:
        raise timed_out(LABEL, timeout_s) from err
    return _Run(proc.returncode, proc.stdout or "")


def _failure(component: str, run: _Run, timeout_s: float) -> PlanningError:
    """E803 for an exit code that is neither a plan nor a proof."""
    code = run.returncode
    if code in _OUT_OF_TIME:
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


@dataclass(frozen=True)
class FastDownward:
    """The Fast Downward adapter. `search`: see `SearchMode`; `quality_budget_s`: the most the
    optimal search may take in `auto` mode (at most half the time limit) before lama-first
    takes over."""

    search: SearchMode = "auto"
    quality_budget_s: float = 2.0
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
        timeout_s: float = DEFAULT_TIMEOUT_S,
        prepared: WarmTranslator | None = None,
    ) -> Plan:
        """A plan for `task`; PlanningError E802 when Fast Downward proves there is none,
        E803 when it fails or runs out of `timeout_s` seconds (translation and search)."""
        deadline = time.monotonic() + timeout_s
        pddl = pddl or emit_pddl(task)
        try:
            install = locate()
            with tempfile.TemporaryDirectory(prefix="skilang-fd-") as tmp:
                Path(tmp, "domain.pddl").write_text(pddl.domain, encoding="utf-8")
                Path(tmp, "problem.pddl").write_text(pddl.problem, encoding="utf-8")
                self._translate(install, tmp, deadline, timeout_s, task, prepared)
                text = self._search(install, tmp, deadline, timeout_s, task)
        finally:
            if prepared is not None:
                prepared.close()
        return plan_from_actions(parse_plan_text(text), task, pddl, self.name)

    def _translate(
        self,
        install: Installation,
        tmp: str,
        deadline: float,
        timeout_s: float,
        task: TaskModel,
        prepared: WarmTranslator | None = None,
    ) -> None:
        if prepared is not None and not prepared.used and prepared.proc.poll() is None:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise timed_out(LABEL, timeout_s)
            try:
                run = _Run(*prepared.run(tmp, remaining))
            except subprocess.TimeoutExpired as err:
                raise timed_out(LABEL, timeout_s) from err
        else:
            # -S: the translator needs only the standard library; skipping site saves ~20 ms.
            cmd = [sys.executable, "-S", "-m", "fast_downward.translate"]
            cmd += ["domain.pddl", "problem.pddl", "--sas-file", "output.sas"]
            run = _run(cmd, tmp, deadline, timeout_s, env=fd_install.translator_env(install))
        if run.returncode == _TRANSLATE_UNSOLVABLE:
            raise unsolvable(task, LABEL)
        if run.returncode != _SOLVED:
            raise _failure("translator", run, timeout_s)

    def _search(
        self, install: Installation, tmp: str, deadline: float, timeout_s: float, task: TaskModel
    ) -> str:
        """Runs the search phases in turn; the plan file's text."""
        phases: list[str] = []
        if self.search == "auto":
            budget = min(self.quality_budget_s, (deadline - time.monotonic()) / 2)
            phases.append(optimal_search(max(budget, 0.01)))
        elif self.search == "quality":
            phases.append(optimal_search())
        if self.search in ("auto", "satisficing"):
            phases.append(LAMA_FIRST_SEARCH)
        run = _Run(_SEARCH_UNSOLVED_INCOMPLETE, "")
        for i, config in enumerate(phases):
            plan_file = Path(tmp, "sas_plan")
            plan_file.unlink(missing_ok=True)
            with open(Path(tmp, "output.sas"), encoding="utf-8") as sas:
                run = _run(
                    [
                        str(install.search_binary),
                        "--search",
                        config,
                        "--internal-plan-file",
                        "sas_plan",
                    ],
                    tmp,
                    deadline,
                    timeout_s,
                    stdin=sas,
                )
            if run.returncode == _SOLVED:
                if not plan_file.is_file():
                    raise PlanningError("E803", f"{LABEL} reported a plan but wrote none")
                return plan_file.read_text(encoding="utf-8")
            if run.returncode == _SEARCH_UNSOLVABLE:
                raise unsolvable(task, LABEL)
            stopped = run.returncode == _SEARCH_UNSOLVED_INCOMPLETE or run.returncode in _GAVE_UP
            if not (stopped and i + 1 < len(phases)):
                break  # a budgeted phase that gave up hands over to the next one
        raise _failure("search", run, timeout_s)

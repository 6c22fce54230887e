"""The child process HyperMapper runs in (hypermapper_backend.py talks to it).

    python -m skilang.runtime.learning.optimizers.hypermapper_child \
        CONFIG LOG WORKDIR SEED DONE PARENT_PID

Isolation: HyperMapper replaces `sys.stdout` for good, prints every iteration, and changes
directory to `$HYPERMAPPER_HOME` when that is set; here it owns a process whose output goes to
the LOG file and whose working directory is WORKDIR. The protocol runs over the process's
original stdin and stdout, one JSON document per line: the child writes `{"ask": [configs]}`
for each batch and reads the batch's results back as `{"losses": [[loss, ...], ...],
"feasible": [bool, ...] or null}` (the flags when the scenario declares the feasibility output
FEASIBLE, null otherwise); `{"done": true}` ends it.

Reproducibility: `random` and `numpy.random` (all the randomness HyperMapper and GPy draw)
are seeded from (SEED, n) whenever the child has n results: at the start (DONE, the results of
its resume data) and after each batch. What it suggests next is then a function of the seed
and the results alone, so a child resumed from the results of k batches suggests what the
uninterrupted one did after them. The parent starts it with a fixed PYTHONHASHSEED, as the
order HyperMapper iterates its sets of configurations follows it.
"""

from __future__ import annotations

import json
import os
import random
import sys
from typing import Any, TextIO

import numpy as np

from skilang.jsonio import loads_bounded, read_json_bounded
from skilang.runtime.learning.optimizers.base import derived_seed
from skilang.runtime.lifetime import die_with_parent
from skilang.runtime.threads import single_threaded_blas

#: The name of HyperMapper's feasibility output (`feasible_output`) in the scenario and data.
FEASIBLE = "feasible"
#: The longest protocol line either side reads (bytes): a batch of 1024 points is ~100 KB.
MAX_LINE = 16 << 20


def reseed(seed: int, results: int) -> None:
    """The global generators seeded from (seed, number of results)."""
    state = derived_seed(seed, results, 6)
    random.seed(state)
    np.random.seed(state)  # HyperMapper has no seed option of its own


def _compat(models: Any) -> None:
    """HyperMapper 2.2 against today's scikit-learn: its one-hot encoding of categorical
    parameters passes `sparse=False`, which scikit-learn 1.4 renamed `sparse_output`."""
    import inspect

    from sklearn.preprocessing import OneHotEncoder

    if "sparse" in inspect.signature(OneHotEncoder.__init__).parameters:
        return

    def encoder(*args: Any, sparse: bool = True, **kwargs: Any) -> OneHotEncoder:
        return OneHotEncoder(*args, sparse_output=sparse, **kwargs)

    models.OneHotEncoder = encoder


def main(config_path: str, log_path: str, workdir: str, seed: int, done: int) -> None:
    proto_out: TextIO = os.fdopen(os.dup(1), "w", buffering=1)
    proto_in: TextIO = sys.stdin
    log = open(log_path, "a", buffering=1)  # noqa: SIM115  # lives as long as the process
    os.dup2(log.fileno(), 1)
    os.dup2(log.fileno(), 2)
    sys.stdout = sys.stderr = log
    os.environ.pop("HYPERMAPPER_HOME", None)
    os.chdir(workdir)
    results = done
    reseed(seed, results)

    from hypermapper import models, optimizer

    _compat(models)
    single_threaded_blas()  # its models' fits share the cores with the loop's workers

    config = read_json_bounded(config_path, max_bytes=MAX_LINE)
    names: list[str] = config["optimization_objectives"]
    constrained = "feasible_output" in config

    def black_box(configs: dict[str, Any]) -> dict[str, Any]:
        nonlocal results
        first = next(iter(configs.values()))
        single = not isinstance(first, list)
        n = 1 if single else len(first)
        batch = [{k: (v if single else v[i]) for k, v in configs.items()} for i in range(n)]
        proto_out.write(json.dumps({"ask": batch}, default=float) + "\n")
        line = proto_in.readline(MAX_LINE + 1)
        if not line:
            raise SystemExit(0)  # the parent went away
        # JSONInputError (too long, too deep, not JSON) ends the child with its reason in the
        # log, which the parent reports
        message = loads_bounded(line, max_bytes=MAX_LINE, what="the learner's message")
        losses: list[list[float]] = message["losses"]
        results += len(losses)
        reseed(seed, results)
        out: dict[str, list[Any]] = {
            name: [row[j] for row in losses] for j, name in enumerate(names)
        }
        if constrained:
            out[FEASIBLE] = [bool(flag) for flag in message["feasible"]]
        return {k: v[0] for k, v in out.items()} if single else out

    optimizer.optimize(config_path, black_box)
    proto_out.write(json.dumps({"done": True}) + "\n")


if __name__ == "__main__":
    die_with_parent(int(sys.argv[6]))  # no optimiser outlives a killed learner
    main(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]))

"""`gp`: noise-aware, constrained multi-objective Bayesian optimisation with Gaussian processes.

An evaluation's objectives and success rate over W randomised worlds are noisy estimates, so
every model here has a noise term: a GP (scikit-learn: Matern 5/2 with a length scale per
parameter, plus a white-noise kernel whose level is fitted) over the parameters, scaled to
[0, 1] (choices one-hot). With a success requirement one GP models the results' violations
(required - success rate) and every acquisition is multiplied by the probability of
feasibility (added, in logarithms). Until a result is feasible the improvement is measured
against the results' own front, infeasible as they are (HyperMapper, too, searches on the
objectives until it has a feasible result): where every result failed alike the violations
rank nothing, and the objectives, which reward getting closer to the task's goal, lead; every
other suggestion until then is uniform, as the objectives' optimum may be infeasible.

The acquisition (option `acquisition`):
- `ehvi` (the default; two objectives): one GP per objective, on losses normalised to [0, 1]
  over the results. The front to improve is the Pareto set of the models' *posterior means* at
  the feasible results (noise-aware: a lucky draw does not set the bar), the reference point
  1.1 in each normalised loss (the worst + 10 % of the range, as the hypervolumes the project
  reports use). A candidate's expected hypervolume improvement is estimated from 128
  quasi-random draws of its posterior (scrambled Sobol, the same for every candidate), each
  improvement exact (`pareto.hypervolume_improvements_2d`). Suggestions still being evaluated
  (several workers) are believed to land at the models' means (a "kriging believer": the
  models conditioned on them, and the front joined by those predicted feasible), so the next
  one looks elsewhere. With one objective or more than two the acquisition is ParEGO's.
- `parego` (Knowles 2006): a weight vector drawn on the simplex scalarises the normalised
  losses with the augmented Chebyshev function max_j w_j y_j + 0.05 sum_j w_j y_j; one GP
  models that scalar; the acquisition is the expected improvement over the best posterior mean
  among the feasible results.

Every acquisition asks about the noise-free functions (the posterior without the fitted
noise: `latent`): a result's noise is no improvement to be had, and counted as one it kept
the search on its best noisy result.

The acquisition is maximised over random candidates and perturbations of the best results
(for `ehvi`, the points of the front). The kernels' hyperparameters are refitted only as the
results grow (every suggestion up to 20 results, then at each 10 % more: `fit_size`), on the
first results, and every model conditions its kernel on all of them. Reproducible and
resumable: suggestion k's weights, candidates and draws are functions of (seed, k), the
hyperparameters of (seed, the first `fit_size(n)` results), and the models are fitted on the
results in the order they were recorded (the loop tells them in id order), so a resumed run,
rebuilt from the results, proposes what the uninterrupted one would have.
"""

from __future__ import annotations

import math
import warnings
import zlib
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TYPE_CHECKING

import numpy as np
from scipy.stats import norm, qmc

from skilang.runtime.learning.optimizers.base import (
    Backend,
    Losses,
    Optimizer,
    OptimizerRun,
    Suggestion,
    Violation,
    derived_seed,
)
from skilang.runtime.learning.pareto import hypervolume_improvements_2d, pareto_indices
from skilang.runtime.learning.space import Params, SearchSpace
from skilang.runtime.threads import one_blas_thread
from skilang.schema import BUILTIN_OPTIMIZERS

if TYPE_CHECKING:
    from sklearn.gaussian_process import GaussianProcessRegressor

#: ParEGO's augmentation weight (keeps weakly dominated points from tying).
RHO = 0.05
#: Random candidates per suggestion, and perturbations around each of the best results.
PERTURBATIONS, BEST = 64, 5
PERTURBATION_SCALE = 0.05  # in the unit cube
#: Posterior draws per candidate for the expected hypervolume improvement (a power of 2: Sobol).
DRAWS = 128
#: Kernel hyperparameters are fitted on at most this many results, spread evenly over the run
#: (the likelihood's gradient costs O(n^3) per step); the model then conditions on all of them.
FIT_POINTS = 150
#: The most results a suggestion's models condition on (`kept`): predicting at the candidates
#: costs O(candidates x n^2), and a raced run has two to three times the evaluations of an
#: unraced one at the same episodes (peg, 2800 episodes: ~850 results, 0.6 s a suggestion
#: conditioned on 700 of them, more than the one-world evaluations it waits for).
MODEL_POINTS = 300
#: The reference point of the normalised losses (worst + 10 % of the range).
REFERENCE = 1.1
#: Kernel hyperparameters are refitted for every suggestion up to this many results, then
#: each time the results have grown by REFIT_GROWTH since the last fit (`fit_size`): fitting
#: them is most of a suggestion's cost (peg, 300 results: 6 of 10 s), conditioning the fitted
#: kernel on every result is not, and a few more results barely move them.
REFIT_ALWAYS, REFIT_GROWTH = 20, 1.1


def fit_size(n: int) -> int:
    """The number of results (the first ones told) whose fit gives the hyperparameters of a
    model of n results: n up to REFIT_ALWAYS, then the largest of 20, 22, 24, 26, 29, ... (each
    REFIT_GROWTH times the one before, rounded) not above n. A function of n alone, so that a
    resumed run fits what the uninterrupted one did."""
    if n <= REFIT_ALWAYS:
        return n
    size = REFIT_ALWAYS
    while (grown := round(size * REFIT_GROWTH)) <= n:
        size = grown
    return size


def kept(feasible: np.ndarray, most: int = MODEL_POINTS) -> np.ndarray:
    """The rows (in order) a model of these results conditions on: all of them up to `most`;
    beyond, a subset of data: the feasible ones (at most half of `most`, spread evenly over
    the run, the last included) and the others spread evenly, the latest included. A function
    of the feasibility flags alone, so that a resumed run keeps what the uninterrupted one
    did."""
    n = len(feasible)
    if n <= most:
        return np.arange(n)

    def spread(rows: np.ndarray, k: int) -> np.ndarray:
        if k >= len(rows):
            return rows
        return rows[np.unique(np.linspace(0, len(rows) - 1, k).round().astype(int))]

    good = spread(np.flatnonzero(feasible), most // 2)
    rest = spread(np.flatnonzero(~feasible), most - len(good))
    return np.sort(np.concatenate([good, rest]))


def latent(model: GaussianProcessRegressor, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The posterior mean and standard deviation at x of the noise-free function, not of a
    new noisy result (scikit-learn's std includes the fitted white noise).

    What the acquisitions ask about: with the noise counted, the best result so far always
    keeps the improvement a lucky draw would bring, and is proposed again and again (peg, 5
    seeds: 18-46 of the last 55 suggestions of 100 within 0.4 N, 2.5 mm and 5 mm/s of one
    point; 6-27 without the noise)."""
    mean, std = model.predict(x, return_std=True)
    # k2: the WhiteKernel `_model` adds; predict scales variances by the targets' variance
    noise = model.kernel_.k2.noise_level * float(np.ravel(model._y_train_std)[0]) ** 2
    return mean, np.sqrt(np.maximum(std**2 - noise, 0.0))


class GaussianProcessOptimizer(Optimizer):
    name = "gp"

    def __init__(
        self,
        space: SearchSpace,
        n_objectives: int,
        seed: int,
        initial_samples: int,
        candidates: int = 2000,
        acquisition: str = "ehvi",  # or "parego"; the schema checks the learn block's option
        workers: int = 1,
    ) -> None:
        super().__init__(space, n_objectives, seed, initial_samples)
        self.candidates = candidates
        self.acquisition = acquisition
        self.workers = max(1, workers)
        self._handed: list[Params] = []  # suggestion k's parameters (observed ones included)
        # suggestion k, computed in the background as soon as the results it reads are told
        self._prepared: dict[int, Future[Params]] = {}
        self._thread: ThreadPoolExecutor | None = None
        # a model's role -> (fit size, the kernel fitted on the first that many results)
        self._kernels: dict[str, tuple[int, object]] = {}

    # ---- encoding: the parameters as a point of the unit cube ------------------------------
    def _encode(self, params: Params) -> np.ndarray:
        out: list[float] = []
        for p in self.space.parameters:
            v = params[p.name]
            if p.type == "choice":
                out.extend(1.0 if c == str(v) else 0.0 for c in p.choices)
                continue
            assert p.low is not None and p.high is not None
            span = p.high - p.low
            out.append((float(v) - p.low) / span if span > 0 else 0.0)
        return np.array(out)

    def _decode(self, x: np.ndarray) -> Params:
        out: Params = {}
        i = 0
        for p in self.space.parameters:
            if p.type == "choice":
                k = len(p.choices)
                out[p.name] = str(p.choices[int(np.argmax(x[i : i + k]))])
                i += k
                continue
            assert p.low is not None and p.high is not None
            value = p.low + float(np.clip(x[i], 0.0, 1.0)) * (p.high - p.low)
            out[p.name] = round(value) if p.type == "int" else value
            i += 1
        return self.space.clip(out)

    def _uniform(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """n points of the cube drawn as SearchSpace.sample_uniform draws parameters, encoded
        (vectorised: 2000 candidates a suggestion)."""
        columns: list[np.ndarray] = []
        for p in self.space.parameters:
            if p.type == "choice":
                columns.append(np.eye(len(p.choices))[rng.integers(len(p.choices), size=n)])
                continue
            assert p.low is not None and p.high is not None
            span = p.high - p.low
            if p.type == "int":
                values = rng.integers(int(p.low), int(p.high) + 1, size=n).astype(float)
                columns.append(((values - p.low) / span if span > 0 else values * 0.0)[:, None])
            else:
                columns.append((rng.random(n) if span > 0 else np.zeros(n))[:, None])
        return np.hstack(columns) if columns else np.empty((n, 0))

    # ---- the models ------------------------------------------------------------------------
    def _model(
        self,
        role: str,
        x: np.ndarray,
        y: np.ndarray,
        *,
        centred: bool = True,
        fit_y: np.ndarray | None = None,
        keep: np.ndarray | None = None,
    ) -> GaussianProcessRegressor:
        """A GP of y over x (rows in the order the results were told), conditioned on the
        rows `keep` (all by default). `centred`: its prior
        mean is the mean of y (y normalised); otherwise 0 (y as given; the kernel's amplitude
        is fitted). The kernel's hyperparameters are those fitted on the first
        `fit_size(len(x))` rows (of `fit_y` where given: targets that do not depend on the
        later rows), kept per `role` until the next fit size."""
        size = fit_size(len(x))
        cached = self._kernels.get(role)
        if cached is None or cached[0] != size:
            head = (y if fit_y is None else fit_y)[:size]
            seed = derived_seed(self.seed, size, 5, zlib.crc32(role.encode()))
            cached = (size, self._fit(x[:size], head, seed, centred=centred).kernel_)
            self._kernels[role] = cached
        if keep is not None:
            x, y = x[keep], y[keep]
        return self._conditioned(cached[1], x, y, centred=centred)

    @staticmethod
    def _fit(x: np.ndarray, y: np.ndarray, seed: int, *, centred: bool) -> GaussianProcessRegressor:
        """A GP of y over x with its kernel's hyperparameters fitted (on at most FIT_POINTS
        rows spread over x)."""
        # imported here: importing scikit-learn sets OpenMP variables in os.environ, which
        # importing skilang must not (tests/test_packaging.py); running this back end may
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

        d = x.shape[1]
        kernel = ConstantKernel(1.0, (1e-3, 1e3)) * Matern(
            length_scale=np.full(d, 0.3), length_scale_bounds=(1e-2, 1e2), nu=2.5
        ) + WhiteKernel(1e-2, (1e-6, 1.0))
        gp = GaussianProcessRegressor(kernel, normalize_y=centred, random_state=seed)
        rows = np.linspace(0, len(x) - 1, min(len(x), FIT_POINTS)).round().astype(int)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gp.fit(x[rows], y[rows])
        return gp

    @staticmethod
    def _conditioned(
        kernel: object, x: np.ndarray, y: np.ndarray, *, centred: bool = True
    ) -> GaussianProcessRegressor:
        """A GP with `kernel` (fitted) conditioned on (x, y), its hyperparameters kept."""
        from sklearn.gaussian_process import GaussianProcessRegressor

        return GaussianProcessRegressor(kernel, normalize_y=centred, optimizer=None).fit(x, y)

    # ---- suggestions: each read from the results told before the one before it ------------
    def _suggestion(self, params: Params) -> Suggestion:
        self._handed.append(params)
        return super()._suggestion(params)

    def _observe(
        self, params: Params, losses: Losses, design: int | None, violation: Violation
    ) -> None:
        self._handed.append(params)

    def _tell(self, key: int, params: Params, losses: Losses, violation: Violation) -> None:
        self._prepare()

    def _reads(self, k: int) -> int:
        """How many results suggestion k reads: those of ids below k - K (K the workers).
        The learning loop asks for k once the results below k - K + 1 are told, so k's
        reads are told one evaluation earlier, and k is computed while the workers run
        (`_prepare`) instead of while one of them waits; it is what a loop with K + 1
        workers would ask, as deterministic, and a function of k alone (a resumed run asks
        what the uninterrupted one did)."""
        return max(0, k - self.workers)

    def _prepare(self) -> None:
        """Starts computing the next suggestion in the background once its results are told."""
        k = self.asked
        if k in self._prepared or self._design_left or len(self.history) < self._reads(k):
            return
        if self._thread is None:
            self._thread = ThreadPoolExecutor(1, thread_name_prefix="gp-suggestion")
        reads = self._reads(k)
        told, pending = list(self.history[:reads]), list(self._handed[reads:k])
        self._prepared[k] = self._thread.submit(self._next_one_thread, k, told, pending)

    def _next_one_thread(
        self, k: int, told: list[tuple[Params, Losses, Violation]], pending: list[Params]
    ) -> Params:
        with one_blas_thread():
            return self._next(k, told, pending)

    def _ask(self, n: int) -> list[Suggestion]:
        out = []
        for _ in range(n):
            k = self.asked
            if k not in self._prepared:
                reads = min(self._reads(k), len(self.history))  # asked early: what is told
                told, pending = list(self.history[:reads]), list(self._handed[reads:k])
                self._prepared[k] = _done(self._next_one_thread(k, told, pending))
            out.append(self._register(self._prepared.pop(k).result()))
            self._prepare()
        return out

    def close(self) -> None:
        if self._thread is not None:
            for future in self._prepared.values():
                future.cancel()
            self._thread.shutdown(wait=True)
            self._thread = None

    def _next(
        self, k: int, told: list[tuple[Params, Losses, Violation]], pending: list[Params]
    ) -> Params:
        """Suggestion k (after the design): one acquisition step on the results `told`, the
        suggestions `pending` (handed out after them) believed at the models' means."""
        rng = np.random.default_rng(derived_seed(self.seed, k, 4))
        done = [
            (self._encode(p), losses, v)
            for p, losses, v in told
            if losses is not None and all(math.isfinite(x) for x in losses)
        ]
        if len(done) < 2:  # nothing to model yet
            return self.space.sample_uniform(rng)
        x = np.array([d[0] for d in done])
        raw = np.array([d[1] for d in done], dtype=float)
        y = _normalised(raw)
        feasible = np.array([v is None or v <= 0.0 for _, _, v in done])
        # the results whose front is to improve: the feasible ones. While none is, all of
        # them, and the objectives alone lead: a GP of violations that are all alike (success
        # 0 in every world) is sure of infeasibility everywhere near the results and ranks the
        # candidates by their distance from them, which sent every suggestion to a corner of
        # the cube (push: one seed of five found nothing feasible in 100 evaluations while the
        # objectives' best candidate lay beside the feasible region)
        bar = x[feasible] if feasible.any() else x
        if not feasible.any() and k % 2:
            # ...but the objectives may also lead to a region that never meets the requirement
            # (push: 70 suggestions at one infeasible optimum), so every other one is uniform,
            # which bounds the wait for a first feasible result by twice random search's
            return self.space.sample_uniform(rng)
        constraint = self._constraint(told)
        keep = kept(feasible)
        if self.acquisition == "ehvi" and y.shape[1] == 2:
            # fitted on the raw losses: the fit then reads only the first results, whichever
            # later ones set the normalisation (a GP of normalised targets is the same)
            models = [
                self._model(f"loss{j}", x, y[:, j], fit_y=raw[:, j], keep=keep) for j in range(2)
            ]
            candidates = self._candidates(rng, x[self._front(models, x, feasible)])
            models, front_x = self._believe(models, constraint, x[keep], y[keep], bar, pending)
            score = self._ehvi(models, candidates, front_x, k)
        else:
            weights = rng.dirichlet(np.ones(y.shape[1]))
            size = fit_size(len(x))  # the fit's own weights and normalisation: see _model
            fit_weights = np.random.default_rng(derived_seed(self.seed, size, 8)).dirichlet(
                np.ones(y.shape[1])
            )
            model = self._model(
                "parego",
                x,
                _chebyshev(y, weights),
                fit_y=_chebyshev(_normalised(raw[:size]), fit_weights),
                keep=keep,
            )
            candidates = self._candidates(rng, x[np.argsort(model.predict(x))[:BEST]])
            mu, sigma = latent(model, candidates)
            score = self._improvement(mu, sigma, float(model.predict(bar).min()))
        if constraint is not None and feasible.any():
            vm, vs = latent(constraint, candidates)
            # the improvement weighted by feasibility, in logarithms: both may be far below
            # float resolution far from the feasible results and still rank candidates there
            log_feasible = norm.logcdf(-vm / np.maximum(vs, 1e-9))
            with np.errstate(divide="ignore"):
                score = np.log(score) + log_feasible if score.max() > 0 else log_feasible
        return self._decode(candidates[int(np.argmax(score))])

    @staticmethod
    def _front(
        models: list[GaussianProcessRegressor], x: np.ndarray, feasible: np.ndarray
    ) -> np.ndarray:
        """Indices into x of the Pareto set of the posterior means at the feasible results
        (all results while none is feasible), at most 2 * BEST of them, spread along it."""
        rows = np.flatnonzero(feasible) if feasible.any() else np.arange(len(x))
        means = np.column_stack([m.predict(x[rows]) for m in models])
        front = rows[pareto_indices(means)]
        if len(front) > 2 * BEST:
            front = front[np.linspace(0, len(front) - 1, 2 * BEST).round().astype(int)]
        return front

    def _believe(
        self,
        models: list[GaussianProcessRegressor],
        constraint: GaussianProcessRegressor | None,
        x: np.ndarray,
        y: np.ndarray,
        feasible_x: np.ndarray,
        handed: list[Params],
    ) -> tuple[list[GaussianProcessRegressor], np.ndarray]:
        """A "kriging believer" for the suggestions still being evaluated (several workers):
        the models conditioned as if their results were the models' means (same kernels, so
        the uncertainty near them shrinks), and the feasible results joined by those predicted
        feasible; the next suggestion then looks elsewhere instead of beside them."""
        if not handed:
            return models, feasible_x
        pending = np.array([self._encode(p) for p in handed])
        xs = np.vstack([x, pending])
        believed = [
            self._conditioned(m.kernel_, xs, np.concatenate([y[:, j], m.predict(pending)]))
            for j, m in enumerate(models)
        ]
        if constraint is not None:
            pending = pending[constraint.predict(pending) <= 0.0]
        return believed, np.vstack([feasible_x, pending])

    def _ehvi(
        self,
        models: list[GaussianProcessRegressor],
        candidates: np.ndarray,
        front_x: np.ndarray,
        k: int,
    ) -> np.ndarray:
        """Monte-Carlo expected hypervolume improvement of each candidate over the front of
        the posterior means at `front_x` (an empty front: the improvement over none)."""
        ref = np.full(2, REFERENCE)
        if len(front_x):
            means = np.column_stack([m.predict(front_x) for m in models])
        else:
            means = np.empty((0, 2))
        mu, sigma = zip(*(latent(m, candidates) for m in models), strict=True)
        mu_c, sigma_c = np.column_stack(mu), np.column_stack(sigma)
        sobol = qmc.Sobol(2, scramble=True, seed=derived_seed(self.seed, k, 7))
        z = norm.ppf(np.clip(sobol.random(DRAWS), 1e-6, 1 - 1e-6))  # (DRAWS, 2)
        draws = mu_c[:, None, :] + sigma_c[:, None, :] * z[None, :, :]
        gains = hypervolume_improvements_2d(means, ref, draws.reshape(-1, 2))
        return gains.reshape(len(candidates), DRAWS).mean(axis=1)

    def _constraint(
        self, told: list[tuple[Params, Losses, Violation]]
    ) -> GaussianProcessRegressor | None:
        """A GP of the violations of every result that has one (failed ones included, with
        the loop's violation), or None without a requirement."""
        known = [(self._encode(p), v) for p, _, v in told if v is not None]
        if not known:
            return None
        x = np.array([t[0] for t in known])
        v = np.array([t[1] for t in known], dtype=float)
        keep = kept(v <= 0.0)
        # prior mean 0, the requirement's boundary: where no result is near, feasibility is a
        # coin toss (P = 0.5), not the run's average (mostly infeasible after the design,
        # which kept the search near its first feasible results: on peg, two of five seeds
        # never tried the gentle searches that met the requirement with half the force)
        return self._model("violation", x, v, centred=False, keep=keep)

    def _candidates(self, rng: np.random.Generator, centres: np.ndarray) -> np.ndarray:
        """Uniform candidates, and perturbations of `centres` (the best results so far)."""
        uniform = self._uniform(rng, self.candidates)
        d = uniform.shape[1]
        near = np.clip(
            centres[:, None, :]
            + rng.normal(0.0, PERTURBATION_SCALE, (len(centres), PERTURBATIONS, d)),
            0.0,
            1.0,
        ).reshape(-1, d)
        return np.vstack([uniform, near])

    @staticmethod
    def _improvement(mu: np.ndarray, sigma: np.ndarray, best: float) -> np.ndarray:
        """Expected improvement below `best` of a minimised quantity."""
        sigma = np.maximum(sigma, 1e-9)
        z = (best - mu) / sigma
        return (best - mu) * norm.cdf(z) + sigma * norm.pdf(z)


def _done(value: Params) -> Future[Params]:
    future: Future[Params] = Future()
    future.set_result(value)
    return future


def _normalised(y: np.ndarray) -> np.ndarray:
    """Losses scaled to [0, 1] per objective over their rows."""
    low, high = y.min(axis=0), y.max(axis=0)
    return (y - low) / np.where(high > low, high - low, 1.0)


def _chebyshev(y: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """ParEGO's augmented Chebyshev scalarisation of normalised losses."""
    return (weights * y).max(axis=1) + RHO * (weights * y).sum(axis=1)


def _create(run: OptimizerRun) -> GaussianProcessOptimizer:
    return GaussianProcessOptimizer(
        run.space,
        run.n_objectives,
        run.seed,
        run.initial_samples,
        candidates=int(run.options["candidates"]),
        acquisition=str(run.options["acquisition"]),
        workers=run.workers,
    )


#: The entry point `gp` of the group `skilang.optimizers` (its options: skilang.schema).
BACKEND = Backend(BUILTIN_OPTIMIZERS["gp"], _create)

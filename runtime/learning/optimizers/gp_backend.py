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
(for `ehvi`, the points of the front). Reproducible and resumable: suggestion k's weights,
candidates, draws and model seeds are functions of (seed, k), and the models are fitted on the
results in the order they were recorded (the loop tells them in id order), so a resumed run,
rebuilt from the results, proposes what the uninterrupted one would have.
"""

from __future__ import annotations

import math
import warnings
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
#: The reference point of the normalised losses (worst + 10 % of the range).
REFERENCE = 1.1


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
    ) -> None:
        super().__init__(space, n_objectives, seed, initial_samples)
        self.candidates = candidates
        self.acquisition = acquisition
        self._pending: dict[int, Params] = {}  # handed out, result not told yet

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
        return np.array([self._encode(self.space.sample_uniform(rng)) for _ in range(n)])

    # ---- the models ------------------------------------------------------------------------
    def _model(
        self, x: np.ndarray, y: np.ndarray, seed: int, *, centred: bool = True
    ) -> GaussianProcessRegressor:
        """A GP of y over x. `centred`: its prior mean is the mean of y (y normalised);
        otherwise 0 (y as given; the kernel's amplitude is fitted)."""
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
        return gp if len(rows) == len(x) else self._condition(gp, x, y, centred=centred)

    @staticmethod
    def _condition(
        model: GaussianProcessRegressor, x: np.ndarray, y: np.ndarray, *, centred: bool = True
    ) -> GaussianProcessRegressor:
        """`model`'s fitted kernel conditioned on (x, y), its hyperparameters kept."""
        from sklearn.gaussian_process import GaussianProcessRegressor

        return GaussianProcessRegressor(model.kernel_, normalize_y=centred, optimizer=None).fit(
            x, y
        )

    def _suggestion(self, params: Params) -> Suggestion:
        s = super()._suggestion(params)
        self._pending[s.key] = params
        return s

    def _tell(self, key: int, params: Params, losses: Losses, violation: Violation) -> None:
        self._pending.pop(key, None)

    def _ask(self, n: int) -> list[Suggestion]:
        with one_blas_thread():
            return [self._register(self._next(self.asked)) for _ in range(n)]

    def _next(self, k: int) -> Params:
        """Suggestion k (after the design): one acquisition step on the results told so far."""
        rng = np.random.default_rng(derived_seed(self.seed, k, 4))
        done = [
            (self._encode(p), losses, v)
            for p, losses, v in self.history
            if losses is not None and all(math.isfinite(x) for x in losses)
        ]
        if len(done) < 2:  # nothing to model yet
            return self.space.sample_uniform(rng)
        x = np.array([d[0] for d in done])
        y = np.array([d[1] for d in done], dtype=float)
        low, high = y.min(axis=0), y.max(axis=0)
        y = (y - low) / np.where(high > low, high - low, 1.0)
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
        constraint = self._constraint(k)
        if self.acquisition == "ehvi" and y.shape[1] == 2:
            models = [self._model(x, y[:, j], derived_seed(self.seed, k, 5, j)) for j in range(2)]
            candidates = self._candidates(rng, x[self._front(models, x, feasible)])
            models, front_x = self._believe(models, constraint, x, y, bar)
            score = self._ehvi(models, candidates, front_x, k)
        else:
            weights = rng.dirichlet(np.ones(y.shape[1]))
            scalar = (weights * y).max(axis=1) + RHO * (weights * y).sum(axis=1)
            model = self._model(x, scalar, derived_seed(self.seed, k, 5))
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
    ) -> tuple[list[GaussianProcessRegressor], np.ndarray]:
        """A "kriging believer" for the suggestions still being evaluated (several workers):
        the models conditioned as if their results were the models' means (same kernels, so
        the uncertainty near them shrinks), and the feasible results joined by those predicted
        feasible; the next suggestion then looks elsewhere instead of beside them."""
        if not self._pending:
            return models, feasible_x
        pending = np.array([self._encode(p) for p in self._pending.values()])
        xs = np.vstack([x, pending])
        believed = [
            self._condition(m, xs, np.concatenate([y[:, j], m.predict(pending)]))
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

    def _constraint(self, k: int) -> GaussianProcessRegressor | None:
        """A GP of the violations of every result that has one (failed ones included, with
        the loop's violation), or None without a requirement."""
        told = [(self._encode(p), v) for p, _, v in self.history if v is not None]
        if not told:
            return None
        x = np.array([t[0] for t in told])
        v = np.array([t[1] for t in told], dtype=float)
        # prior mean 0, the requirement's boundary: where no result is near, feasibility is a
        # coin toss (P = 0.5), not the run's average (mostly infeasible after the design,
        # which kept the search near its first feasible results: on peg, two of five seeds
        # never tried the gentle searches that met the requirement with half the force)
        return self._model(x, v, derived_seed(self.seed, k, 6), centred=False)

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


def _create(run: OptimizerRun) -> GaussianProcessOptimizer:
    return GaussianProcessOptimizer(
        run.space,
        run.n_objectives,
        run.seed,
        run.initial_samples,
        candidates=int(run.options["candidates"]),
        acquisition=str(run.options["acquisition"]),
    )


#: The entry point `gp` of the group `skilang.optimizers` (its options: skilang.schema).
BACKEND = Backend(BUILTIN_OPTIMIZERS["gp"], _create)

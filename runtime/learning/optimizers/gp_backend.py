"""`gp`: noise-aware, constrained multi-objective Bayesian optimisation with Gaussian processes.

An evaluation's objectives and success rate over W randomised worlds are noisy estimates, so
every model here has a noise term. Each suggestion after the prior initial design is one
ParEGO step (Knowles 2006): a weight vector drawn on the simplex scalarises the results'
losses, normalised per objective to [0, 1], with the augmented Chebyshev function
max_j w_j y_j + 0.05 sum_j w_j y_j; a GP (scikit-learn: Matern 5/2 with a length scale per
parameter, plus a white-noise kernel whose level is fitted) models that scalar over the
parameters, scaled to [0, 1] (choices one-hot). With a success requirement a second GP models
the results' violations (required - success rate), and the acquisition is the expected
improvement over the best *posterior mean* among the feasible results (not the best observed
value, which noise makes optimistic) times the probability of feasibility; until a result is
feasible it is the probability of feasibility alone. The acquisition is maximised over random
candidates and perturbations of the best results.

Reproducible and resumable: suggestion k's weights, candidates and model seeds are functions
of (seed, k), and the models are fitted on the results in the order they were recorded (the
loop tells them in id order), so a resumed run, rebuilt from the results, proposes what the
uninterrupted one would have.
"""

from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING

import numpy as np
from scipy.stats import norm
from skilang.runtime.learning.optimizers.base import (
    Optimizer,
    Suggestion,
    derived_seed,
)
from skilang.runtime.learning.space import Params, SearchSpace

if TYPE_CHECKING:
    from sklearn.gaussian_process import GaussianProcessRegressor

#: ParEGO's augmentation weight (keeps weakly dominated points from tying).
RHO = 0.05
#: Random candidates per suggestion, and perturbations around each of the best results.
PERTURBATIONS, BEST = 64, 5
PERTURBATION_SCALE = 0.05  # in the unit cube


class GaussianProcessOptimizer(Optimizer):
    name = "gp"

    def __init__(
        self,
        space: SearchSpace,
        n_objectives: int,
        seed: int,
        initial_samples: int,
        candidates: int = 2000,
    ) -> None:
        super().__init__(space, n_objectives, seed, initial_samples)
        self.candidates = candidates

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
    def _model(self, x: np.ndarray, y: np.ndarray, seed: int) -> GaussianProcessRegressor:
        # imported here: importing scikit-learn sets OpenMP variables in os.environ, which
        # importing skilang must not (tests/test_packaging.py); running this back end may
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

        d = x.shape[1]
        kernel = ConstantKernel(1.0, (1e-3, 1e3)) * Matern(
            length_scale=np.full(d, 0.3), length_scale_bounds=(1e-2, 1e2), nu=2.5
        ) + WhiteKernel(1e-2, (1e-6, 1.0))
        gp = GaussianProcessRegressor(kernel, normalize_y=True, random_state=seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gp.fit(x, y)
        return gp

    def _ask(self, n: int) -> list[Suggestion]:
        out = []
        for _ in range(n):
            out.append(self._register(self._next(self.asked)))
        return out

    def _next(self, k: int) -> Params:
        """Suggestion k (after the design): one ParEGO step on the results told so far."""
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
        weights = rng.dirichlet(np.ones(y.shape[1]))
        scalar = (weights * y).max(axis=1) + RHO * (weights * y).sum(axis=1)
        model = self._model(x, scalar, derived_seed(self.seed, k, 5))
        constraint = self._constraint(k)
        feasible = np.array([v is None or v <= 0.0 for _, _, v in done])
        candidates = self._candidates(rng, x, model)
        mu, sigma = model.predict(candidates, return_std=True)
        if constraint is None:
            score = self._improvement(mu, sigma, float(model.predict(x).min()))
        else:
            vm, vs = constraint.predict(candidates, return_std=True)
            p_feasible = norm.cdf(-vm / np.maximum(vs, 1e-9))
            if feasible.any():
                best = float(model.predict(x[feasible]).min())
                score = self._improvement(mu, sigma, best) * p_feasible
            else:
                score = p_feasible
        return self._decode(candidates[int(np.argmax(score))])

    def _constraint(self, k: int) -> GaussianProcessRegressor | None:
        """A GP of the violations of every result that has one (failed ones included, with
        the loop's violation), or None without a requirement."""
        told = [(self._encode(p), v) for p, _, v in self.history if v is not None]
        if not told:
            return None
        x = np.array([t[0] for t in told])
        v = np.array([t[1] for t in told], dtype=float)
        return self._model(x, v, derived_seed(self.seed, k, 6))

    def _candidates(
        self, rng: np.random.Generator, x: np.ndarray, model: GaussianProcessRegressor
    ) -> np.ndarray:
        uniform = self._uniform(rng, self.candidates)
        best = x[np.argsort(model.predict(x))[:BEST]]
        near = np.clip(
            best[:, None, :]
            + rng.normal(0.0, PERTURBATION_SCALE, (len(best), PERTURBATIONS, x.shape[1])),
            0.0,
            1.0,
        ).reshape(-1, x.shape[1])
        return np.vstack([uniform, near])

    @staticmethod
    def _improvement(mu: np.ndarray, sigma: np.ndarray, best: float) -> np.ndarray:
        """Expected improvement below `best` of a minimised quantity."""
        sigma = np.maximum(sigma, 1e-9)
        z = (best - mu) / sigma
        return (best - mu) * norm.cdf(z) + sigma * norm.pdf(z)

"""The three identification methods, each minimising an :class:`~copskin.sysid.identify.Objective`.

All start from the nominal parameters ``x0`` (log scale), stay inside the log-scale bounds and
stop after about ``budget`` rollouts; the objective keeps the best point any of them
evaluated, and that point is the result.

* :func:`least_squares` — ``scipy.optimize.least_squares`` (trust-region reflective, bounds)
  on the residual vector ``r(x)`` (simulated minus recorded angles, ``‖r‖² = MSE``). Its
  Jacobian is forward differences in log space (step ``1e-3``, i.e. 0.1 %), the ``n``
  perturbed parameter sets simulated in one parallel rollout call: an iteration costs
  ``n + 1`` rollouts. Deterministic: the seed does not matter.
* :func:`cmaes` — CMA-ES (``cma``) on the bounds normalised to ``[0, 1]^n``, ``sigma0 = 0.2``,
  population ``4 + ⌊3 ln n⌋``; each generation is one parallel rollout call. Seeded.
* :func:`bayesopt` — Bayesian optimisation with optuna's Gaussian-process sampler (as the
  paper), log-uniform priors on the bounds, the nominal point as the first trial, one
  rollout per trial (trials are sequential). Seeded.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

__all__ = ["least_squares", "cmaes", "bayesopt", "METHODS"]


def least_squares(obj, x0: np.ndarray, budget: int, seed: int = 0, fd_step: float = 1e-3) -> None:
    """Nonlinear least squares on the residuals (see the module docstring)."""
    import scipy.optimize

    space = obj.space
    n = space.size
    cache: dict[bytes, np.ndarray] = {}

    def fun(x):
        key = np.asarray(x, dtype=np.float64).tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = obj.residuals(np.asarray(x)[None])[0]
        return cache[key]

    def jac(x):
        f0 = fun(x)
        step = np.where(x + fd_step <= space.upper, fd_step, -fd_step)
        X = x[None, :] + np.diag(step)
        R = obj.residuals(X)
        return ((R - f0[None]) / step[:, None]).T

    lo, hi = space.lower, space.upper
    x0 = np.clip(x0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
    iters = max(1, int(budget) // (n + 1))
    scipy.optimize.least_squares(fun, x0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
                                 max_nfev=iters, ftol=1e-10, xtol=1e-10, gtol=1e-10)


def _cma_seed(seed: int) -> int:
    s = int(np.random.SeedSequence(int(seed)).generate_state(1)[0]) % (2 ** 31 - 1)
    return s or 1


def cmaes(obj, x0: np.ndarray, budget: int, seed: int = 0, sigma0: float = 0.2, popsize: int | None = None) -> None:
    """CMA-ES on the normalised bounds (see the module docstring)."""
    import cma

    space = obj.space
    n = space.size
    pop = popsize or 4 + int(3 * math.log(n))
    obj.cost(x0[None])
    opts = {"bounds": [0.0, 1.0], "seed": _cma_seed(seed), "popsize": pop, "verbose": -9,
            "maxfevals": max(pop, int(budget) - 1), "tolfun": 1e-14, "tolx": 1e-10, "tolfunhist": 1e-14}
    es = cma.CMAEvolutionStrategy(space.normalize(x0).tolist(), sigma0, opts)
    while not es.stop() and obj.replay.rollouts - obj.rollouts0 + pop <= budget:
        U = np.asarray(es.ask())
        costs = obj.cost(space.denormalize(U))
        es.tell(list(U), costs.tolist())


def bayesopt(obj, x0: np.ndarray, budget: int, seed: int = 0, startup: int = 10) -> None:
    """Gaussian-process Bayesian optimisation with optuna (see the module docstring)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    space = obj.space
    labels = space.labels()
    with warnings.catch_warnings():  # deterministic_objective is marked experimental
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.GPSampler(seed=int(seed), n_startup_trials=startup, deterministic_objective=True)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    lo, hi = np.exp(space.lower), np.exp(space.upper)
    study.enqueue_trial({k: float(np.clip(v, a, b)) for k, v, a, b in zip(labels, np.exp(x0), lo, hi)})
    for _ in range(max(1, int(budget))):
        trial = study.ask()
        x = np.log([trial.suggest_float(k, a, b, log=True) for k, a, b in zip(labels, lo, hi)])
        study.tell(trial, float(obj.cost(x[None])[0]))


METHODS = {"lsq": least_squares, "cmaes": cmaes, "bo": bayesopt}

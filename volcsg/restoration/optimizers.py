"""Optimisers of the destinations ``d_i`` (the paper's genetic optimisation).

Each takes ``(fitness, init, bounds, generations, seed)`` (``fitness`` maps creatures
``(S, 3M)`` to ``(S,)``; ``init`` is the initial population; ``bounds = (lo, hi)``)
and returns ``(best creature, its fitness, best fitness per generation)``.  Any
callable of that form can be passed as ``optimizer=``.
"""
from __future__ import annotations

import numpy as np


def differential_evolution(fitness, init, bounds, generations, seed):
    """scipy's differential_evolution from the given population (vectorised)."""
    from scipy.optimize import differential_evolution as de

    history = []

    def cb(intermediate_result):
        history.append(float(intermediate_result.fun))

    res = de(lambda x: fitness(x.T), bounds=list(zip(bounds[0], bounds[1])), init=init,
             maxiter=int(generations), seed=_scipy_seed(seed), polish=False, tol=0.0, atol=0.0,
             vectorized=True, updating="deferred", callback=cb)
    return res.x, float(res.fun), history


def _scipy_seed(seed):
    """``seed`` as scipy takes it: an int below 2^32 as it is (the streams of the seeds
    people use unchanged), a larger one (up to 2^63 - 1, the rule of every seed in volcsg)
    through numpy's Generator, which takes any whole number >= 0."""
    seed = int(seed)
    return seed if seed < 2 ** 32 else np.random.default_rng(seed)


def genetic(fitness, init, bounds, generations, seed, elite=2, tournament=3, alpha=0.3, sigma=0.1):
    """A plain real-coded genetic algorithm: tournament selection, BLX-alpha crossover,
    Gaussian mutation (``sigma`` of the bound width, one gene in ten), ``elite`` kept."""
    rng = np.random.default_rng(seed)
    lo, hi = bounds
    pop = np.array(init, dtype=np.float64)
    f = fitness(pop)
    history = []
    for _ in range(int(generations)):
        order = np.argsort(f)
        kids = [pop[order[:elite]]]
        n = len(pop) - elite
        pick = rng.integers(0, len(pop), size=(2, n, tournament))
        a = pop[pick[0][np.arange(n), np.argmin(f[pick[0]], axis=1)]]
        b = pop[pick[1][np.arange(n), np.argmin(f[pick[1]], axis=1)]]
        u = rng.uniform(-alpha, 1 + alpha, size=a.shape)
        child = a + u * (b - a)
        mut = rng.random(child.shape) < 0.1
        child = child + mut * rng.normal(0.0, sigma, child.shape) * (hi - lo)
        kids.append(np.clip(child, lo, hi))
        pop = np.vstack(kids)
        f = np.concatenate([f[order[:elite]], fitness(pop[elite:])])
        history.append(float(f.min()))
    i = int(np.argmin(f))
    return pop[i], float(f[i]), history


OPTIMIZERS = {"differential_evolution": differential_evolution, "genetic": genetic}

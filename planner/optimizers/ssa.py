"""Salp Swarm Algorithm: Mirjalili et al., Adv. Eng. Software 114 (2017) 163-191, as used by
Saxena & Dewangan (Eq. 6-8, Algorithm 1).

Leaders   x_j = F_j + c1((ub_j - lb_j) c2 + lb_j)   if c3 >= 0.5        (Eq. 6)
          x_j = F_j - c1((ub_j - lb_j) c2 + lb_j)   otherwise
          c1 = 2 exp(-(4 l / L)^2)                                        (Eq. 7)
Followers x_i = (x_i + x_{i-1}) / 2, x_{i-1} already moved this iteration (Eq. 8)

Reading of the paper: its Eq. 6 writes the branch as c3 >= 0 with c3 ~ U(0, 1), which would
make the second branch dead, and Algorithm 1 has a single leader (i == 1). We implement the
original SSA.m, which every public copy agrees on: the first half of the population (i <= N/2)
leads, c2 and c3 are drawn per salp and dimension, and the branch threshold is 0.5. The food
is the best-so-far and is replaced only by a strictly better salp; there is no per-salp
selection. Bounds are amended (clipped) after each move. Iteration 1 evaluates the initial
population; iterations l = 2..L move the chain, so the budget is pop * L evaluations.
"""

from __future__ import annotations

import math

import numpy as np

from .. import kernels
from .base import Optimizer


def c1_schedule(l: int, L: int) -> float:  # noqa: E741 - the paper's symbols
    """Eq. 7: exploration weight, from 2 down to ~0 over the run."""
    return 2.0 * math.exp(-((4.0 * l / L) ** 2))


def salp_step(
    X: np.ndarray, food: np.ndarray, c1: float, lb: np.ndarray, ub: np.ndarray,
    rng: np.random.Generator, out: np.ndarray | None = None, *, compiled: bool = True,
) -> np.ndarray:
    """One SSA move of the whole chain (returns the new positions, clipped; into `out` if
    given). The first half leads; c2, c3 are drawn per leader and dimension. `compiled`
    picks the numba kernel, else numpy (the same numbers, bit for bit: the peers' updates
    are numpy, so the comparison times SSA this way)."""
    n, dim = X.shape
    lead = n // 2 if n > 1 else 1
    c2, c3 = rng.random((2, lead, dim))  # the same draws as c2 then c3, in one call
    out = np.empty_like(X) if out is None else out
    if compiled:
        kernels.salp_chain(X, food, c1, lb, ub, c2, c3, out)
    else:
        salp_chain_numpy(X, food, c1, lb, ub, c2, c3, out)
    return out


def salp_chain_numpy(X, food, c1, lb, ub, c2, c3, out) -> None:
    """kernels.salp_chain in numpy: leaders by Eq. 6, followers by the recurrence of Eq. 8,
    y_i = (x_i + y_{i-1}) / 2, as one linear filter (scipy.signal.lfilter; halving is exact,
    so 0.5 x + 0.5 y is the kernel's 0.5 (x + y) to the bit), then the bounds."""
    from scipy.signal import lfilter

    lead = c2.shape[0]
    step = c1 * ((ub - lb) * c2 + lb)
    out[:lead] = np.where(c3 >= 0.5, food + step, food - step)
    if len(X) > lead:
        out[lead:len(X)] = lfilter([0.5], [1.0, -0.5], X[lead:], axis=0,
                                   zi=0.5 * out[lead - 1][None])[0]
    np.clip(out[:len(X)], lb, ub, out=out[:len(X)])


class SSA(Optimizer):
    """The paper's SSA, faithful: `--algorithm ssa`. `compiled=False` moves the chain with
    numpy instead of numba (identical results; what the comparison times)."""

    def __init__(self, *, compiled: bool = True, **kw):
        kw.setdefault("name", "ssa")
        super().__init__(**kw)
        self.compiled = compiled

    def ask(self) -> np.ndarray:
        if self.iteration == 0:
            self.X = self.initial_population()
        else:
            c1 = c1_schedule(self.iteration + 1, self.iters)
            self.X = salp_step(self.X, self.best_x, c1, self.lb, self.ub, self.rng,
                               compiled=self.compiled)
        return self.X


class HybridSSA(SSA):
    """Our default (`--algorithm hssa`): the paper's SSA chain for three quarters of the
    population, and a local search around the food for the last quarter: Gaussian moves
    whose width follows c1 (wide early, fine late), half of them moving a single waypoint-
    sized block of coordinates. The paper proposes such a hybrid as future work; the
    evaluation budget is unchanged (pop * iters)."""

    block: int = 3  # coordinates moved together: one waypoint, the map's dimension

    def __init__(self, *, block: int = 3, **kw):
        """`block`: the map's dimension (2 or 3), so that a one-waypoint move moves exactly
        one waypoint's coordinates (planner.multi passes world.dim)."""
        kw.setdefault("name", "hssa")
        super().__init__(**kw)
        self.block = block

    def ask(self) -> np.ndarray:
        if self.iteration == 0:
            self.X = self.initial_population()
            return self.X
        n_local = max(1, self.pop // 4)
        n_chain = self.pop - n_local
        c1 = c1_schedule(self.iteration + 1, self.iters)
        X = np.empty_like(self.X)
        salp_step(self.X[:n_chain], self.best_x, c1, self.lb, self.ub, self.rng, out=X[:n_chain])
        # Gaussian moves around the food, half of them of one waypoint only (keeps the rest of
        # a good route)
        sigma = (self.ub - self.lb) * (0.01 + 0.1 * c1 / 2.0)
        normal = self.rng.standard_normal((n_local, self.dim))
        pick = self.rng.integers(0, max(1, self.dim // self.block), size=n_local)
        kernels.local_moves(self.best_x, sigma, normal, pick, self.block, self.lb, self.ub, X[n_chain:])
        self.X = X
        return self.X

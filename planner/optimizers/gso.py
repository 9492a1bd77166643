"""Glowworm Swarm Optimization: Krishnanand & Ghose, Swarm Intelligence 3 (2009) 87-124
("Glowworm swarm optimization for simultaneous capture of multiple local optima of
multimodal functions"), Section 3.

Luciferin   l_i(t+1) = (1 - rho) l_i(t) + gamma J(x_i(t+1))                         (Eq. 1)
Neighbours  N_i(t) = {j : ||x_j - x_i|| < r_d^i(t), l_i(t) < l_j(t)}
Choice      p_ij = (l_j - l_i) / sum_{k in N_i} (l_k - l_i)                          (Eq. 2)
Movement    x_i(t+1) = x_i(t) + s (x_j - x_i) / ||x_j - x_i||                        (Eq. 3)
Range       r_d^i(t+1) = min(r_s, max(0, r_d^i(t) + beta (n_t - |N_i(t)|)))          (Eq. 4)

The paper's constants: rho = 0.4, gamma = 0.6, beta = 0.08, n_t = 5, l_0 = 5. It leaves the
step s and the sensor range r_s to the problem (s = 0.03 and r_s = 3 on its [-3, 3]^2 tests,
0.005 and 0.5 of the box's side). We scale them by the box's diagonal instead: s = 0.005 *
||ub - lb|| and r_s = r_d(0) = 0.5 * ||ub - lb||, which is not the paper's ratio to its
diagonal (0.03 / 8.49 = 0.0035, 3 / 8.49 = 0.35): our choice, a step and range about 1.4x
the paper's in 2D, larger still in more dimensions. J = -cost, since GSO maximises. A glowworm with
no brighter neighbour stays put and is evaluated again, so every iteration costs exactly pop
evaluations. Iteration 1 evaluates the initial swarm and sets l(1) by Eq. 1 from l_0.
"""

from __future__ import annotations

import numpy as np

from .base import Optimizer


def glowworm_step(
    X: np.ndarray, luciferin: np.ndarray, r_d: np.ndarray, s: float, r_s: float,
    beta: float, n_t: int, lb: np.ndarray, ub: np.ndarray, rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Movement (Eq. 2-3) and range update (Eq. 4): returns (new positions, new ranges)."""
    from scipy.spatial.distance import cdist

    n = len(X)
    dist = cdist(X, X)  # (i, j): ||x_j - x_i||, without the (n, n, dim) differences
    gain = luciferin[None, :] - luciferin[:, None]  # l_j - l_i
    nb = (dist < r_d[:, None]) & (gain > 0)
    weight = np.where(nb, gain, 0.0)
    total = weight.sum(axis=1)
    cum = np.cumsum(weight, axis=1)
    u = rng.random(n) * total
    j = np.minimum((cum <= u[:, None]).sum(axis=1), n - 1)  # roulette wheel (Eq. 2)
    moves = total > 0
    rows = np.arange(n)
    step = X[j] - X
    norm = np.maximum(dist[rows, j], 1e-300)[:, None]
    new = np.where(moves[:, None], X + s * step / norm, X)
    r_new = np.minimum(r_s, np.maximum(0.0, r_d + beta * (n_t - nb.sum(axis=1))))
    return np.clip(new, lb, ub), r_new


class GSO(Optimizer):
    """Glowworm swarm optimization, faithful: `--algorithm gso`."""

    def __init__(self, *, rho: float = 0.4, gamma: float = 0.6, beta: float = 0.08,
                 n_t: int = 5, l0: float = 5.0, step_frac: float = 0.005,
                 range_frac: float = 0.5, **kw):
        kw.setdefault("name", "gso")
        super().__init__(**kw)
        self.rho, self.gamma, self.beta, self.n_t = rho, gamma, beta, n_t
        diag = float(np.linalg.norm(self.ub - self.lb))
        self.s = step_frac * diag
        self.r_s = range_frac * diag
        self.luciferin = np.full(self.pop, l0)
        self.r_d = np.full(self.pop, self.r_s)

    def ask(self) -> np.ndarray:
        if self.iteration == 0:
            self.X = self.initial_population()
        else:
            self.X, self.r_d = glowworm_step(
                self.X, self.luciferin, self.r_d, self.s, self.r_s, self.beta, self.n_t,
                self.lb, self.ub, self.rng,
            )
        return self.X

    def tell(self, F: np.ndarray) -> None:
        super().tell(F)
        self.luciferin = (1.0 - self.rho) * self.luciferin - self.gamma * np.asarray(F, float)

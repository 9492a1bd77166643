"""Improved Bat Algorithm: the Enhanced Bat Algorithm (EBA) of Yilmaz & Kucuksille, "A new
modification approach on bat algorithm for solving optimization problems", Applied Soft
Computing 28 (2015) 259-275, on top of Yang's bat algorithm (NICSO 2010, Eq. 2-6).

Saxena & Dewangan never say which "improved bat algorithm" they ran (no citation, no
equations): EBA is our choice of a published, cited improvement of BA, not the paper's.

The paper (abstract, verified) enhances BA's local and global search by three methods and
calls the result EBA. As we read them: IS1 a nonlinearly decreasing inertia weight on the
velocity, IS2 a velocity that is pulled towards the best bat and towards a random other
bat, with weights that move from exploration to exploitation over the run, IS3 a hybrid
local search that scatters invasive-weed (IWO, Mehrabian & Lucas 2006) seeds around good
bats. With g = ((T - t) / T)^n (t the iteration, T the budget, n the modulation index):

IS1  w = w_fin + (w_init - w_fin) g                                  w 0.9 -> 0.2, n = 2
IS2  f_i = f_min + (f_max - f_min) beta,  beta ~ U(0, 1)             (Yang Eq. 2)
     v_i' = w v_i + [(x* - x_i) xi1 + (x_k - x_i) xi2] f_i,  x_k a random other bat
     xi1 = 1 + (xi_init - 1) g,  xi2 = 1 - xi1                       xi1 0.6 -> 1
     x_i' = x_i + v_i'                                               (Yang Eq. 4)
IS3  if rand > r_i: x_i' = x_p + mean(A) N(0, sigma^2),  sigma = sigma_fin + (sigma_init
     - sigma_fin) g (IWO's spatial dispersion), around a parent x_p that gets
     s_p = floor(s_min + (s_max - s_min) (F_worst - F_p) / (F_worst - F_best)) seeds
     (IWO's reproduction), s in [0, 5], sigma 1 -> 0
Accept if rand < A_i and f(x_i') <= f(x_i): keep x_i', A_i <- alpha A_i,
     r_i <- r_i0 (1 - exp(-gamma t))                                 (Yang Eq. 6)
Constants f in [0, 2], A_0 = 1, r_i0 = 0.5, alpha = gamma = 0.9 (Yang's demo values).

What we verified, and against what. The stored copy of the paper we could reach
(slideshare, HannahBaker865506) gives only its first page: title, journal, authors and the
abstract, which names the three methods and EBA; the method section, its equation numbers
and its parameter table were not reachable, so no equation number of the 2015 paper is
cited here. The forms and constants above come from two public implementations that cite
the paper: one codes IS1-IS3 with w 0.9 -> 0.2, xi_init = 0.6, n = 2, s in [0, 5] and
sigma 1 -> 0, the local seeds scaled by the mean loudness; the other states that the paper
suggests w_init = 0.9 and w_final = 0.2 with the (1 - t/T)^2 schedule. They agree with each
other; they are not the paper. Not verified: the sign convention of the attraction term
(we use x* - x_i, which pulls bats towards the best; Yang's Eq. 3 writes x_i - x*), how
x_k is drawn (we draw one other bat uniformly per bat), and A_0, r_i0, alpha, gamma,
f_min, f_max (kept at Yang's values).

Adaptations, all for the budget of exactly pop evaluations per iteration. IS3 in the paper
produces s_p seeds per selected bat, evaluates all of them and keeps the best; here a
walking bat proposes one seed, its parent drawn with probability proportional to s_p (the
share of the paper's seeds that would land around that parent), and that one seed is the
only evaluation. sigma is in units of 0.01 (ub - lb) per coordinate (the paper's sigma is
absolute on benchmark boxes). IS3 is part of what the paper calls EBA, so it is on by
default; `iwo=False` gives IS1 + IS2 over Yang's walk x* + eps mean(A) 0.01 (ub - lb),
eps ~ U(-1, 1) (Yang Eq. 5), for a bat algorithm without the hybrid.
"""

from __future__ import annotations

import numpy as np

from .base import Optimizer


def seed_counts(F: np.ndarray, smin: float, smax: float) -> np.ndarray:
    """IWO reproduction: seeds per parent, linear in cost from s_max (best) to s_min (worst)."""
    lo, hi = float(F.min()), float(F.max())
    if not np.isfinite(hi - lo) or hi == lo:
        return np.full(F.shape, float(smax))
    return np.floor(smin + (smax - smin) * (hi - F) / (hi - lo))


def bat_step(
    X: np.ndarray, F: np.ndarray, V: np.ndarray, best: np.ndarray, A: np.ndarray,
    r: np.ndarray, w: float, xi1: float, sigma: float, fmin: float, fmax: float,
    walk: np.ndarray, lb: np.ndarray, ub: np.ndarray, rng: np.random.Generator,
    iwo: bool = True, smin: float = 0.0, smax: float = 5.0,
) -> tuple[np.ndarray, np.ndarray]:
    """One proposal per bat (IS1-IS3): returns (candidates clipped, new velocities)."""
    n, dim = X.shape
    f = fmin + (fmax - fmin) * rng.random(n)[:, None]
    k = (np.arange(n) + rng.integers(1, max(2, n), n)) % n  # a random other bat
    V = w * V + ((best - X) * xi1 + (X[k] - X) * (1.0 - xi1)) * f
    cand = X + V
    local = rng.random(n) > r
    if iwo:
        s = seed_counts(F, smin, smax)
        parent = rng.choice(n, size=n, p=s / s.sum())
        seeds = X[parent] + A.mean() * sigma * walk * rng.normal(size=(n, dim))
    else:
        seeds = best + A.mean() * walk * rng.uniform(-1.0, 1.0, (n, dim))
    cand = np.where(local[:, None], seeds, cand)
    return np.clip(cand, lb, ub), V


class IBA(Optimizer):
    """Yilmaz & Kucuksille's enhanced bat algorithm (EBA): `--algorithm iba`."""

    def __init__(self, *, fmin: float = 0.0, fmax: float = 2.0, A0: float = 1.0,
                 r0: float = 0.5, alpha: float = 0.9, gamma: float = 0.9,
                 xi_init: float = 0.6, n_mod: float = 2.0, w_init: float = 0.9,
                 w_fin: float = 0.2, sigma_init: float = 1.0, sigma_fin: float = 0.0,
                 smin: float = 0.0, smax: float = 5.0, iwo: bool = True,
                 walk_frac: float = 0.01, **kw):
        kw.setdefault("name", "iba")
        super().__init__(**kw)
        self.fmin, self.fmax, self.alpha, self.gamma = fmin, fmax, alpha, gamma
        self.r0, self.xi_init, self.n_mod = r0, xi_init, n_mod
        self.w_init, self.w_fin = w_init, w_fin
        self.sigma_init, self.sigma_fin = sigma_init, sigma_fin
        self.smin, self.smax, self.iwo = smin, smax, iwo
        self.walk = walk_frac * (self.ub - self.lb)
        self.A = np.full(self.pop, A0)
        self.r = np.zeros(self.pop)  # r_i(0) = r0 (1 - e^0) = 0: early on every bat walks
        self.V = np.zeros((self.pop, self.dim))
        self.P = None  # accepted positions and their costs
        self.PF = None

    def ask(self) -> np.ndarray:
        if self.iteration == 0:
            self.X = self.initial_population()
            return self.X
        t, T = self.iteration, self.iters
        g = ((T - t) / T) ** self.n_mod
        w = self.w_fin + (self.w_init - self.w_fin) * g
        xi1 = 1.0 + (self.xi_init - 1.0) * g
        sigma = self.sigma_fin + (self.sigma_init - self.sigma_fin) * g
        self.X, self.V = bat_step(
            self.P, self.PF, self.V, self.best_x, self.A, self.r, w, xi1, sigma,
            self.fmin, self.fmax, self.walk, self.lb, self.ub, self.rng,
            iwo=self.iwo, smin=self.smin, smax=self.smax,
        )
        return self.X

    def tell(self, F: np.ndarray) -> None:
        super().tell(F)
        F = np.asarray(F, float)
        if self.P is None:
            self.P, self.PF = self.X.copy(), F.copy()
            return
        accept = (self.rng.random(self.pop) < self.A) & (F <= self.PF)
        self.P[accept] = self.X[accept]
        self.PF[accept] = F[accept]
        self.A = np.where(accept, self.alpha * self.A, self.A)
        self.r = np.where(accept, self.r0 * (1.0 - np.exp(-self.gamma * self.iteration)), self.r)

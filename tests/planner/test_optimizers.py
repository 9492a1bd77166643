"""Every registered optimizer: reproducible from its seed, exact budget, and a known answer on
the sphere; SSA's move checked against a hand computation from the same random draws."""

import numpy as np
import pytest

from missions import load_map
from planner.optimizers import ALGORITHMS, make, minimize, salp_step
from planner.problem import RouteProblem

# Best cost every one of seeds 0-2 reaches on the 5-dim sphere in [-5.12, 5.12]^5 with
# pop 30 and 200 iterations (a random point scores ~44). Measured values are about 100x
# below these, except GSO and BBO, which are slow on smooth functions by design (GSO moves
# a fixed step s per iteration; BBO only recombines and mutates coordinates).
SPHERE_TOL = {
    "ssa": 1e-8, "hssa": 1e-6, "woa": 1e-20, "sca": 1e-8, "gso": 0.5, "pso": 1e-8,
    "iba": 1e-5, "bbo": 1.0, "gwo": 1e-20,
}


def sphere(X: np.ndarray) -> np.ndarray:
    return np.sum(X * X, axis=1)


def run(name, fun, lb, ub, pop, iters, seed):
    opt = make(name, lb=lb, ub=ub, pop=pop, iters=iters, rng=np.random.default_rng(seed))
    return minimize(fun, opt)


@pytest.fixture(scope="module")
def route_problem():
    w = load_map("map1")
    v = w.vehicles[0]
    return RouteProblem(w, v.start, v.goal)


@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_same_seed_same_result(name, route_problem):
    p = route_problem
    a = run(name, p, p.lb, p.ub, 12, 10, seed=7)
    b = run(name, p, p.lb, p.ub, 12, 10, seed=7)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.fun == b.fun
    np.testing.assert_array_equal(a.history, b.history)
    c = run(name, p, p.lb, p.ub, 12, 10, seed=8)
    assert not np.array_equal(a.x, c.x)


@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_budget_is_pop_times_iters(name):
    calls = []

    def fun(X):
        calls.append(len(X))
        return sphere(X)

    r = run(name, fun, np.full(4, -1.0), np.full(4, 2.0), 9, 13, seed=0)
    assert r.nfev == 9 * 13 == sum(calls)
    assert calls == [9] * 13
    assert r.nit == 13 and r.history.shape == (13,)
    assert np.all(np.diff(r.history) <= 0)  # best so far never gets worse
    assert r.fun == r.history[-1] == pytest.approx(float(sphere(r.x[None])[0]))
    assert np.all(r.x >= -1.0) and np.all(r.x <= 2.0)


@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_sphere_known_answer(name):
    assert name in SPHERE_TOL, f"add a documented sphere tolerance for {name!r}"
    lb, ub = np.full(5, -5.12), np.full(5, 5.12)
    worst = max(run(name, sphere, lb, ub, 30, 200, seed=s).fun for s in range(3))
    assert worst < SPHERE_TOL[name]


def test_salp_step_matches_hand_computation():
    X = np.array([[0.0, 1.0], [2.0, -1.0], [4.0, 3.0], [-2.0, 0.5], [1.0, 1.0]])
    food = np.array([0.5, -0.5])
    lb, ub = np.array([-3.0, -2.0]), np.array([5.0, 2.5])
    c1 = 0.8
    got = salp_step(X, food, c1, lb, ub, np.random.default_rng(42))

    draws = np.random.default_rng(42)
    lead = 2  # first half of 5 salps (i <= N/2 with integer division)
    c2 = draws.random((lead, 2))
    c3 = draws.random((lead, 2))
    chain = [[0.0, 0.0] for _ in range(5)]
    for i in range(lead):
        for j in range(2):
            step = c1 * ((ub[j] - lb[j]) * c2[i, j] + lb[j])
            chain[i][j] = food[j] + step if c3[i, j] >= 0.5 else food[j] - step
    for i in range(lead, 5):
        for j in range(2):
            chain[i][j] = (X[i, j] + chain[i - 1][j]) / 2.0
    want = [[min(max(chain[i][j], lb[j]), ub[j]) for j in range(2)] for i in range(5)]
    np.testing.assert_allclose(got, np.array(want), rtol=0, atol=1e-15)


def test_unknown_algorithm_names_the_choices():
    with pytest.raises(ValueError, match="choose from .*ssa"):
        make("nope", lb=[0], ub=[1], pop=2, iters=2, rng=np.random.default_rng(0))


def test_glowworm_moves_a_step_towards_a_brighter_neighbour_only():
    from planner.optimizers.gso import glowworm_step

    X = np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 10.0]])
    luc = np.array([1.0, 2.0, 0.5])  # 1 is brightest; 2 is out of everyone's range
    r_d = np.array([3.0, 3.0, 3.0])
    lb, ub = np.full(2, -20.0), np.full(2, 20.0)
    new, r_new = glowworm_step(X, luc, r_d, 0.25, 5.0, 0.08, 5, lb, ub, np.random.default_rng(0))
    np.testing.assert_allclose(new[0], [0.25, 0.0])  # Eq. 3: a step s towards worm 1
    np.testing.assert_array_equal(new[1:], X[1:])  # no brighter neighbour: stays
    np.testing.assert_allclose(r_new, np.minimum(5.0, r_d + 0.08 * (5 - np.array([1, 0, 0]))))


def test_hybrid_moves_one_whole_waypoint_of_a_2d_route():
    """On a 2D map a one-waypoint local move changes exactly the 2 coordinates of one
    waypoint (block follows the map's dimension, as planner.multi passes it)."""
    from planner.optimizers import HybridSSA

    dim = 20  # K = 10 waypoints in 2D
    opt = HybridSSA(lb=np.zeros(dim), ub=np.ones(dim), pop=8, iters=5,
                    rng=np.random.default_rng(0), block=2)
    opt.tell(np.arange(8.0) * 0 + np.sum(opt.ask(), axis=1))
    food = opt.best_x.copy()
    X = opt.ask()
    n_local = max(1, opt.pop // 4)
    moved = X[-n_local:][0] != food  # the even rows of the local search move one block
    idx = np.flatnonzero(moved)
    assert len(idx) == 2 and idx[0] % 2 == 0 and idx[1] == idx[0] + 1


@pytest.mark.parametrize("n", [1, 2, 7, 20])
def test_numpy_salp_chain_is_the_compiled_one_to_the_bit(n):
    rng = np.random.default_rng(n)
    X, food = rng.normal(size=(n, 18)) * 5, rng.normal(size=18)
    lb, ub = np.full(18, -3.0), np.full(18, 4.0)
    a = salp_step(X, food, 1.3, lb, ub, np.random.default_rng(1), compiled=True)
    b = salp_step(X, food, 1.3, lb, ub, np.random.default_rng(1), compiled=False)
    np.testing.assert_array_equal(a, b)


def test_ssa_with_the_numpy_update_gives_the_compiled_run(route_problem):
    p = route_problem
    runs = [minimize(p, make("ssa", lb=p.lb, ub=p.ub, pop=20, iters=25, compiled=c,
                             rng=np.random.default_rng(3))) for c in (True, False)]
    np.testing.assert_array_equal(runs[0].x, runs[1].x)
    np.testing.assert_array_equal(runs[0].history, runs[1].history)

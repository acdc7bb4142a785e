"""Two first-order lags coupled in a loop: Jacobi and Gauss-Seidel converge to the analytic solution at first order."""
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import fixture_fmus  # noqa: E402

import cosim  # noqa: E402

A1, B1, A2, B2, X0, T = 1.0, 1.0, 2.0, -3.0, 1.0, 2.0


def loop_scenario(fmus, algorithm, step):
    return {
        "components": {
            "p": {"fmu": str(fmus["lag"]), "parameters": {"a": A1, "b": B1, "x0": X0}},
            "q": {"fmu": str(fmus["lag"]), "parameters": {"a": A2, "b": B2}},
        },
        "connections": [{"from": "q.y", "to": "p.u"}, {"from": "p.y", "to": "q.u"}],
        "run": {"stop": T, "step": step, "algorithm": algorithm, "output_interval": 0.1},
    }


def analytic(t):
    a = np.array([[-A1, B1], [B2, -A2]])
    return np.array([expm(a * ti) @ np.array([X0, 0.0]) for ti in t])


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss_seidel"])
def test_first_order_convergence(algorithm):
    fmus = fixture_fmus()
    errors = []
    for h in (0.02, 0.01, 0.005):
        r = cosim.run(loop_scenario(fmus, algorithm, h))
        assert r.status == "ok"
        assert r.time[-1] == pytest.approx(T)
        exact = analytic(r.time)
        sim = np.column_stack([r.values("p.y"), r.values("q.y")])
        errors.append(np.max(np.abs(sim - exact)))
    assert errors[0] / errors[1] > 1.6
    assert errors[1] / errors[2] > 1.6
    assert errors[1] / errors[2] < 2.5  # first order, not better
    assert errors[2] < 0.01


def test_gauss_seidel_beats_jacobi_here():
    fmus = fixture_fmus()
    err = {}
    for algorithm in ("jacobi", "gauss_seidel"):
        r = cosim.run(loop_scenario(fmus, algorithm, 0.01))
        exact = analytic(r.time)
        err[algorithm] = np.max(np.abs(r.values("p.y") - exact[:, 0]))
    assert err["gauss_seidel"] < err["jacobi"]


def test_jacobi_first_step_is_exact_zero_order_hold():
    """One Jacobi step: each lag sees the other's initial output, so the values follow the ZOH formula."""
    fmus = fixture_fmus()
    h = 0.1
    s = loop_scenario(fmus, "jacobi", h)
    s["run"].update(stop=h, output_interval=h)
    r = cosim.run(s)
    e1, e2 = np.exp(-A1 * h), np.exp(-A2 * h)
    assert r.values("p.y")[-1] == pytest.approx(e1 * X0)              # q.y(0) = 0
    assert r.values("q.y")[-1] == pytest.approx((1 - e2) * B2 * X0 / A2)  # p.y(0) = X0
    assert list(r.values("time")) == pytest.approx([0.0, h])

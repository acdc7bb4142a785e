"""The overshoot metric: how far a signal passes its final value, in the direction it moved."""
import math

import numpy as np
import pytest

from cosim.metrics import metric
from cosim.results import Result


def _result(t, x):
    return Result(columns=["p.x"], time=t, data=x[:, None])


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_second_order_step_overshoot_is_exp_of_minus_pi_zeta_over_sqrt(zeta, sign):
    t = np.linspace(0.0, 80.0, 800001)     # settled: exp(-0.2 x 80) = 1e-7
    wd = math.sqrt(1.0 - zeta ** 2)
    x = 1.0 - np.exp(-zeta * t) * (np.cos(wd * t) + zeta / wd * np.sin(wd * t))
    spec = {"type": "overshoot", "of": "p.x"}
    expected = math.exp(-math.pi * zeta / wd)
    assert metric(spec, _result(t, 3.0 + sign * x)) == pytest.approx(expected, rel=1e-6)


def test_monotone_decay_has_no_overshoot():
    t = np.linspace(0.0, 10.0, 1001)
    assert metric({"type": "overshoot", "of": "p.x", "window": [2.0, 10.0]}, _result(t, -np.exp(-t))) == 0.0

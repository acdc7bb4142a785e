"""The report's measures on synthetic records with known answers."""
import numpy as np
import pytest

from cosim.apps.report import DEFAULT_SPEC, Report, load_spec
from cosim.results import Result

T = np.arange(0.0, 10.0, 1e-3)


def report_with(**runs):
    rep = Report.__new__(Report)
    rep.results = {name: Result(list(cols), T, np.column_stack(list(cols.values()))) for name, cols in runs.items()}
    rep.quick, rep.accuracy = False, []
    return rep


def test_error_regression_recovers_a_rate_leak():
    load = 3.0 * np.sin(2 * np.pi * 0.25 * T)
    truth = np.cos(2 * np.pi * 0.5 * T)
    leak = 0.0047 * np.gradient(load, T)
    rep = report_with(a={"x.hat": truth + leak + 1e-4 * np.sin(40 * T), "x.true": truth, "x.load": load})
    m = {"kind": "error_regression", "run": "a", "of": "x.hat", "ref": "x.true", "against": "x.load"}
    assert rep.measure(dict(m, value="coefficient")) == pytest.approx(0.0047, rel=1e-3)
    assert rep.measure(dict(m, value="explained")) > 0.999


def test_rms_difference_and_finals():
    rep = report_with(clean={"e.y": np.sin(T), "e.z": np.full_like(T, 2.0)},
                      noisy={"e.y": np.sin(T) + 0.5, "e.z": np.full_like(T, 2.0)})
    assert rep.measure({"kind": "rms_difference", "run": "noisy", "run2": "clean", "of": "e.y", "per": 0.01}) \
        == pytest.approx(50.0)
    rep = report_with(s={"a.y": np.full_like(T, 1.0), "b.y": np.full_like(T, 10.0), "c.y": np.full_like(T, 9.0)})
    assert rep.measure({"kind": "finals", "run": "s", "of": ["a.y", "b.y"], "value": "ratio_db"}) == pytest.approx(20.0)
    assert rep.measure({"kind": "finals", "run": "s", "of": ["a.y", "b.y", "c.y"], "value": "smallest_rise"}) \
        == pytest.approx(-1.0)


def test_transfer_minus_takes_off_a_direct_term():
    rng = np.random.default_rng(1)
    u = rng.standard_normal(len(T))
    rep = report_with(r={"p.u": u, "p.y": 40.0 * u + 0.5 * u})
    f, H = rep.transfer({"run": "r", "input": "p.u", "output": "p.y", "minus": 40.0})
    assert np.allclose(np.abs(H[1:]), 0.5, rtol=1e-6)


def test_quick_report_marks_the_accuracy_claim_not_measured():
    rep = report_with()
    rep.quick, rep.claims = True, []
    rep.spec = {"claims": [{"paper": "accuracy", "measure": {"kind": "accuracy", "run": "x", "signal": "c.y"},
                            "expect": {"below": 0.005}}]}
    rep.judge()
    assert rep.claims[0]["verdict"] == "skipped" and "not measured" in rep.claims[0]["measured"]


def test_shipped_spec_loads():
    spec = load_spec(DEFAULT_SPEC)
    assert {"dc", "torque_decoupled", "sweep_kbeta"} <= set(spec["runs"])

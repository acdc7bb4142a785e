"""FMI 3 arrays and structural parameters: the state-space fixture (tests/fixtures/cosim_fixture_statespace.c),
x' = A x + B u, y = C x + D u with m, n, r structural. Array start values are lists, arrays connect whole or by
element, and each element is a column (m.y[1], ...). m, n and r are set in configuration mode: with the defaults
the run is compared with fmpy.simulate_fmu; set to m = n = r = 2, which fmpy cannot (it sets structural parameters
outside configuration mode, which the fixture refuses as FMI requires), with the closed form."""
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import statespace_fixture  # noqa: E402

import cosim  # noqa: E402
from cosim.kernel import path  # noqa: E402

A = [[-1.0, 2.0], [-3.0, -4.0]]
B = [[1.0, 0.0], [0.5, 1.0]]
C = [[1.0, 0.0], [1.0, -1.0]]
D = [[0.0, 0.5], [0.0, 0.0]]
X0 = [1.0, -1.0]


@pytest.fixture(scope="module")
def fmu():
    path_ = statespace_fixture()
    if path_ is None:
        pytest.skip("no C compiler for the fixture")
    return path_


def two_by_two(fmu, interface="co_simulation"):
    return {"components": {"m": {"fmu": str(fmu), "interface": interface,
                                 "parameters": {"m": 2, "n": 2, "r": 2, "A": A, "B": B, "C": C, "D": D, "x0": X0}}},
            "inputs": [{"to": "m.u[1]", "type": "constant", "value": 1.0},
                       {"to": "m.u[2]", "type": "step", "height": -2.0, "start_time": 1.0}],
            "run": {"stop": 3.0, "step": 0.01, "output_interval": 0.1}}


def closed_form(t, right=False):
    """y at the times t of the 2 x 2 system from x0, u = (1, -2 for t >= 1), exactly. Co-Simulation reads y after
    the step that ends there, whose input (held) is the one before the jump at 1; Model Exchange sets the input at
    the jump itself (a solver stop): right=True takes the input after it."""
    a, b, c, d = map(np.array, (A, B, C, D))
    out = []
    for ti in t:
        x = np.array(X0)
        for t0, t1, u in ((0.0, min(ti, 1.0), [1.0, 0.0]), (1.0, ti, [1.0, -2.0])):
            if t1 > t0:
                phi = expm(a * (t1 - t0))
                x = phi @ x + np.linalg.solve(a, (phi - np.eye(2)) @ (b @ u))
        u = [1.0, -2.0] if ti > 1.0 + 1e-12 or right and ti >= 1.0 - 1e-12 else [1.0, 0.0]
        out.append(c @ x + d @ np.array(u))
    return np.array(out)


@pytest.mark.parametrize("interface", ["co_simulation", "model_exchange"])
def test_the_default_sizes_match_fmpy(fmu, interface):
    import fmpy
    r = cosim.run({"components": {"m": {"fmu": str(fmu), "interface": interface}},
                   "inputs": [{"to": "m.u", "type": "constant", "value": 1.0}],
                   "run": {"step": 0.01, "output_interval": 0.1}})
    assert r.status == "ok", r.error
    assert r.columns == ["m.u[1]", "m.y[1]"]   # a whole array is a column per element
    ref = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation" if interface == "co_simulation" else "ModelExchange",
                            start_values={"u": [1.0]}, output_interval=0.1, step_size=0.01)
    theirs = dict(zip(np.round(ref["time"], 9), ref["y"][:, 0]))
    ours = r.values("m.y[1]")
    gap = max(abs(y - theirs[round(t, 9)]) for t, y in zip(r.time, ours))
    # measured: 3.3e-16 in Co-Simulation (fmpy steps (n + 1) h - n h); 1.0e-5 in Model Exchange: CVode at rtol
    # 1e-6 here (2.8e-6 from the exact solution) against fmpy's default 1e-5 (9.6e-6 from it)
    assert gap < (1e-12 if interface == "co_simulation" else 2e-5)


@pytest.mark.parametrize("interface", ["co_simulation", "model_exchange"])
def test_structural_sizes_m_n_r_2_against_the_closed_form(fmu, interface):
    data = two_by_two(fmu, interface)
    if interface == "model_exchange":
        data["components"]["m"]["solver"] = {"rtol": 1e-10, "atol": 1e-12}
    plan = cosim.validate(cosim.from_dict(data))
    assert plan.components["m"].shape("A") == (2, 2) and plan.components["m"].shape("y") == (2,)
    if interface == "co_simulation":
        assert path(plan) == ("python", "'m.u[1]' is an element of an array; the kernel exchanges scalars only")
    r = cosim.run(data)
    assert r.status == "ok", r.error
    assert r.columns == ["m.u[1]", "m.u[2]", "m.y[1]", "m.y[2]"]
    y = closed_form(r.time, right=interface == "model_exchange")
    # Co-Simulation: RK4 in 1 ms substeps (measured 4.0e-13); Model Exchange: CVode at rtol 1e-10 (4.3e-10)
    tolerance = 1e-11 if interface == "co_simulation" else 1e-8
    np.testing.assert_allclose(r.values("m.y[1]"), y[:, 0], rtol=0, atol=tolerance)
    np.testing.assert_allclose(r.values("m.y[2]"), y[:, 1], rtol=0, atol=tolerance)


def test_fmpy_cannot_set_the_structural_parameters(fmu):
    """The evidence why the 2 x 2 case is checked against the closed form, not fmpy."""
    import fmpy
    with pytest.raises(Exception, match=r"fmi3SetUInt64 failed with status 3"):
        fmpy.simulate_fmu(str(fmu), start_values={"m": 2, "n": 2, "r": 2})


def test_arrays_connect_whole_and_by_element(fmu):
    first = {"m": 2, "n": 2, "r": 2, "A": A, "B": B, "C": C, "D": D, "x0": X0}
    data = {"components": {"a": {"fmu": str(fmu), "parameters": first},
                           "b": {"fmu": str(fmu), "parameters": dict(first, D=[[1.0, 0.0], [0.0, 1.0]])},
                           "c": {"fmu": str(fmu)}},   # the default sizes: u and y have one element
            "connections": [{"from": "a.y", "to": "b.u"},            # whole arrays, 2 -> 2
                            {"from": "b.y[2]", "to": "c.u[1]"}],     # an element
            "inputs": [{"to": "a.u", "type": "constant", "value": 0.5}],   # a signal onto a whole array
            "run": {"stop": 1.0, "step": 0.01, "output_interval": 0.5,
                    "outputs": ["a.y", "b.u", "b.y", "c.u", "c.y"]}}
    r = cosim.run(data)
    assert r.status == "ok", r.error
    assert r.columns == ["a.y[1]", "a.y[2]", "b.u[1]", "b.u[2]", "b.y[1]", "b.y[2]", "c.u[1]", "c.y[1]"]
    assert np.array_equal(r.values("b.u[1]"), r.values("a.y[1]")) and np.array_equal(r.values("b.u[2]"),
                                                                                     r.values("a.y[2]"))
    assert np.array_equal(r.values("c.u[1]"), r.values("b.y[2]"))


def test_array_checks_name_the_key(fmu):
    def error(data):
        with pytest.raises(cosim.ScenarioError) as e:
            cosim.validate(cosim.from_dict(data))
        return str(e.value)
    base = two_by_two(fmu)
    data = two_by_two(fmu)
    data["components"]["m"]["parameters"]["A"] = [1.0, 2.0, 3.0]
    assert error(data) == ("components.m.parameters.A: 'A' is an array of shape 2x2 here: give a list of 4 values "
                           "(nested lists row by row, or flat), got [1.0, 2.0, 3.0]")
    data = dict(base, inputs=[{"to": "m.u[3]", "type": "constant", "value": 1.0}])
    assert error(data) == ("inputs[0].to: 'u[3]' is not an element of 'u', an array of shape 2 here "
                           "(indices from 1)")
    data = dict(base, components={"m": base["components"]["m"], "c": {"fmu": str(fmu)}},
                connections=[{"from": "m.y", "to": "c.u"}])
    assert error(data) == ("connections[0]: 'm.y' has 2 values (shape 2), 'c.u' 1 (shape 1); connect arrays of one "
                           "size, or elements")
    data = dict(base, metrics=[{"name": "e", "type": "rms", "of": "m.y"}])
    assert error(data) == "metrics[0].of: 'm.y' is an array: a metric takes one element, like y[1]"


def test_a_partly_driven_array_input_keeps_its_other_elements(fmu):
    data = two_by_two(fmu)
    data["inputs"] = [{"to": "m.u[2]", "type": "constant", "value": 1.0}]   # u[1] stays at its start, 0
    data["components"]["m"]["start"] = {"u": [0.0, 0.0]}
    data["run"]["outputs"] = ["m.u", "m.y"]
    r = cosim.run(data)
    assert r.status == "ok", r.error
    assert list(r.values("m.u[1]")) == [0.0] * 31 and list(r.values("m.u[2]")) == [1.0] * 31

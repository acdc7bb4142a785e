"""Gauss-Seidel order and algebraic-loop detection, on plain data and on FMUs."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import fixture_fmus  # noqa: E402

import cosim  # noqa: E402
from cosim import graph  # noqa: E402

# the EPS-like loop: column -> {tire, ecu} -> column; the column's loop outputs are states
LOOP = [("column", "delta", "tire", "delta"), ("column", "omega", "ecu", "omega_meas"),
        ("tire", "tau_load", "column", "tau_load"), ("ecu", "tau_motor", "column", "tau_motor")]
FEEDTHROUGH = {"column": {"delta": set(), "omega": set(), "accel": {"tau_load", "tau_motor"}},
               "tire": {"tau_load": {"delta"}}, "ecu": {"tau_motor": {"omega_meas"}}}


@pytest.mark.parametrize("listing", [["ecu", "tire", "column"], ["tire", "column", "ecu"],
                                     ["column", "ecu", "tire"]])
def test_delay_component_goes_first(listing):
    order = graph.gauss_seidel_order(listing, LOOP, FEEDTHROUGH)
    assert order[0] == "column"
    assert sorted(order) == ["column", "ecu", "tire"]
    # the other two keep scenario order
    rest = [c for c in listing if c != "column"]
    assert order[1:] == rest


@pytest.mark.parametrize("listing", [["ecu", "tire", "column"], ["tire", "ecu", "column"]])
def test_two_delays_the_one_feeding_more_goes_first(listing):
    # as with the real blocks: the controller's output is a state too, so column and ecu both act as delays
    ft = dict(FEEDTHROUGH, ecu={"tau_motor": set()})
    assert graph.gauss_seidel_order(listing, LOOP, ft) == ["column", "ecu", "tire"]


def test_feedthrough_chain_is_topological():
    # a is a delay; b -> c -> d are feedthrough in the loop a -> b -> c -> d -> a
    conns = [("a", "y", "b", "u"), ("b", "y", "c", "u"), ("c", "y", "d", "u"), ("d", "y", "a", "u")]
    ft = {"a": {"y": set()}, "b": {"y": {"u"}}, "c": {"y": {"u"}}, "d": {"y": {"u"}}}
    assert graph.gauss_seidel_order(["d", "c", "b", "a"], conns, ft) == ["a", "b", "c", "d"]


def test_strongly_connected_components_in_topological_order():
    conns = [("src", "y", "x", "u"), ("x", "y", "z", "u"), ("z", "y", "x", "v"), ("z", "y", "sink", "u")]
    assert graph.strongly_connected(["sink", "z", "x", "src"], conns) == [["src"], ["z", "x"], ["sink"]]


def test_algebraic_loop_named_from_an_output():
    conns = [("a", "y", "b", "u"), ("b", "y", "a", "u")]
    ft = {"a": {"y": {"u"}}, "b": {"y": {"u"}}}
    assert graph.format_loop(graph.algebraic_loop(conns, ft)) == "a.y -> b.u -> b.y -> a.u"


def test_feedthrough_to_an_unconnected_output_is_no_loop():
    assert graph.algebraic_loop(LOOP, FEEDTHROUGH) is None


def test_no_loop_when_one_side_has_no_feedthrough():
    conns = [("a", "y", "b", "u"), ("b", "y", "a", "u")]
    assert graph.algebraic_loop(conns, {"a": {"y": set()}, "b": {"y": {"u"}}}) is None


def gain_loop(fmus, first, second, algorithm="gauss_seidel"):
    return {
        "components": {"g1": {"fmu": str(fmus[first])}, "g2": {"fmu": str(fmus[second])}},
        "connections": [{"from": "g1.y", "to": "g2.u"}, {"from": "g2.y", "to": "g1.u"}],
        "run": {"stop": 0.1, "step": 0.01, "algorithm": algorithm},
    }


def test_fmu_algebraic_loop_is_an_error_for_gauss_seidel():
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(gain_loop(fixture_fmus(), "gain", "gain")))
    assert str(e.value) == ("connections: algebraic loop through direct feedthrough: g1.y -> g2.u -> g2.y -> g1.u; "
                            "declare output dependencies in the FMUs (missing ones mean 'depends on all inputs'), "
                            "state them with components.<name>.feedthrough, solve the loop at every step with "
                            "run.iterate_loops, or use run.algorithm: jacobi")


def test_undeclared_dependencies_mean_feedthrough():
    # lag_nodeps is the lag with y depending on u declared, like an FMU without dependency information
    with pytest.raises(cosim.ScenarioError, match=r"g1\.y -> g2\.u -> g2\.y -> g1\.u"):
        cosim.validate(cosim.from_dict(gain_loop(fixture_fmus(), "gain", "lag_nodeps")))


def test_scenario_states_feedthrough_of_a_contractless_fmu():
    data = gain_loop(fixture_fmus(), "gain", "lag_nodeps")
    data["components"]["g2"]["feedthrough"] = {"y": []}  # the lag's y is a state: no direct feedthrough
    assert cosim.validate(cosim.from_dict(data)).order == ["g2", "g1"]
    data["components"]["g2"]["feedthrough"] = {"y": ["uu"]}
    with pytest.raises(cosim.ScenarioError, match=r"^components\.g2\.feedthrough\.y: unknown variable 'uu'"):
        cosim.validate(cosim.from_dict(data))


def test_fmu_algebraic_loop_is_a_warning_for_jacobi():
    plan = cosim.validate(cosim.from_dict(gain_loop(fixture_fmus(), "gain", "gain", "jacobi")))
    assert plan.warnings == ["algebraic loop through direct feedthrough: g1.y -> g2.u -> g2.y -> g1.u "
                             "(jacobi delays every connection by one step)"]


def test_fmu_order_lag_before_gain():
    fmus = fixture_fmus()
    s = {"components": {"g": {"fmu": str(fmus["gain"]), "parameters": {"k": -2.0}},
                        "p": {"fmu": str(fmus["lag"]), "parameters": {"x0": 1.0}}},
         "connections": [{"from": "p.y", "to": "g.u"}, {"from": "g.y", "to": "p.u"}],
         "run": {"stop": 0.1, "step": 0.1, "algorithm": "gauss_seidel"}}
    assert cosim.validate(cosim.from_dict(s)).order == ["p", "g"]
    r = cosim.run(s)
    # Gauss-Seidel: g sees p's new output at once; p saw g.y(0) = -2 over the step
    import math
    p1 = math.exp(-0.1) * 1.0 + (1 - math.exp(-0.1)) * (-2.0)
    assert r.values("p.y")[-1] == pytest.approx(p1)
    assert r.values("g.y")[-1] == pytest.approx(-2.0 * p1)

"""Model Exchange components: the partition against closed forms (bouncing ball) and against the monolithic
reference (the EPS loop with column, tire and ECU all ME), mixed ME/CS convergence, failures and checks."""
import functools
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import ball_fixture, column_rel_rms, fixture_fmus  # noqa: E402

import cosim  # noqa: E402
from models import reference  # noqa: E402

SCENARIOS = Path(__file__).resolve().parents[1] / "cosim" / "scenarios"
V = 10 / 3.6
G, E = 9.81, 0.7


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def ball(request):
    path = ball_fixture(request.param)
    if path is None:
        pytest.skip("no C compiler for the ME fixture")
    return path


def ball_scenario(path, stop=2.0, **parameters):
    return {"components": {"ball": {"fmu": str(path), "interface": "model_exchange", "parameters": parameters,
                                    "solver": {"method": "cvode", "rtol": 1e-12, "atol": 1e-14}}},
            "run": {"stop": stop, "step": 0.01}}


def bounce_times(count, h0=1.0):
    """Closed form: first impact at sqrt(2 h0 / g), then flights of 2 e^k v1 / g."""
    t1, v1 = math.sqrt(2 * h0 / G), math.sqrt(2 * G * h0)
    return [t1 + sum(2 * E ** i * v1 / G for i in range(1, k)) for k in range(1, count + 1)]


def test_bouncing_ball_state_and_time_events(ball):
    r = cosim.run(ball_scenario(ball))
    assert r.status == "ok", r.error
    bounces, last = r.values("ball.bounces"), r.values("ball.last_bounce")
    exact = bounce_times(5)
    assert exact[3] < 2.0 < exact[4]
    assert bounces[-1] == 4
    changed = np.nonzero(np.diff(bounces))[0] + 1
    assert len(changed) == 4
    for i in changed:   # the time of the k-th bounce, as the FMU saw it in event mode
        assert last[i] == pytest.approx(exact[int(bounces[i]) - 1], abs=1e-9)   # measured up to 8e-12
    # time events every 0.25 s from nextEventTime, the last one at the stop time
    assert r.values("ball.ticks")[-1] == 8
    assert r.values("ball.last_tick")[-1] == pytest.approx(2.0, abs=1e-12)
    # free fall before the first bounce, bounce height e^2 after it
    before = r.time < exact[0]
    np.testing.assert_allclose(r.values("ball.h")[before], 1.0 - G * r.time[before] ** 2 / 2, atol=1e-9)
    assert r.values("ball.h").min() >= -1e-9
    apex = exact[0] + E * math.sqrt(2 * G) / G
    assert np.interp(apex, r.time, r.values("ball.h")) == pytest.approx(E ** 2, abs=1e-4)  # 10 ms samples


def test_fixture_is_valid(ball):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(ball)) == []


def test_step_event_from_completed_integrator_step(ball):
    """The ball asks for event mode after the first accepted step ending at t >= 0.2; the partition returns
    from the solver at every 10 ms communication point, so the event lands on 0.2."""
    r = cosim.run(ball_scenario(ball, stop=0.4, step_event_time=0.2))
    assert r.status == "ok", r.error
    events = r.values("ball.step_events")
    assert events[-1] == 1
    assert r.time[np.argmax(events > 0)] == pytest.approx(0.2, abs=1e-12)
    np.testing.assert_allclose(r.values("ball.h"), 1.0 - G * r.time ** 2 / 2, atol=1e-9)  # nothing else moved


def test_me_failure_keeps_the_rows_so_far(ball):
    r = cosim.run(ball_scenario(ball, fail_time=0.3))
    assert r.status == "failed"
    function = "fmi2GetDerivatives" if "Ball2" in ball.name else "fmi3GetContinuousStateDerivatives"
    assert r.error.startswith(f"ball: {function} returned error at t = ")
    assert "; FMU log: ball gave up at t=0.300" in r.error
    assert 0.28 <= r.time[-1] <= 0.3 and r.steps == round(r.time[-1] / 0.01)
    np.testing.assert_allclose(r.values("ball.h"), 1.0 - G * r.time ** 2 / 2, atol=1e-9)


def test_scipy_solvers_refuse_event_indicators(ball):
    data = ball_scenario(ball)
    data["components"]["ball"]["solver"]["method"] = "bdf"
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(data))
    assert str(e.value) == ("components.ball.solver.method: solver bdf does not handle event indicators "
                            "(component ball has 1); use method: cvode")


def test_solver_settings_must_agree_and_need_me(ball):
    data = ball_scenario(ball)
    data["components"]["other"] = dict(data["components"]["ball"], solver={"rtol": 1e-6})
    with pytest.raises(cosim.ScenarioError, match=r"^components.other.solver: differs from components.ball.solver"):
        cosim.validate(cosim.from_dict(data))
    data["components"]["other"] = {"fmu": str(fixture_fmus()["lag"]), "solver": {"rtol": 1e-6}}
    with pytest.raises(cosim.ScenarioError, match=r"^components.other.solver: applies to interface: model_exchange"):
        cosim.validate(cosim.from_dict(data))


# --- the EPS loop --------------------------------------------------------------------------------------------

def eps_scenario(stop=None, release=None, step=None, rtol=None, method=None, ecu="model_exchange", mode=None,
                 fmi_version=None, loop_iterations=None, base="torque_estimation_me"):
    """The all-ME scenario with changes; base closed_loop_lqr: its connections, with the tire added, all ME."""
    with open(SCENARIOS / f"{base}.yaml") as f:
        sc = yaml.safe_load(f)
    comps = sc["components"]
    if "tire" not in comps:
        comps["tire"] = {"block": "LuGreTire"}
        sc["connections"] += [{"from": "column.delta", "to": "tire.delta"},
                              {"from": "column.delta_dot", "to": "tire.delta_dot"},
                              {"from": "tire.tau_load", "to": "column.tau_load"}]
        sc["inputs"].append({"to": "tire.v", "type": "constant", "value": V})
        for c in comps.values():
            c["interface"] = "model_exchange"
        comps["column"]["solver"] = {"method": "cvode", "rtol": 1e-8, "atol": 1e-12}
        sc["run"]["outputs"] = ["column.omega_sw"]
    comps["ecu"]["interface"] = ecu
    if mode:
        comps["ecu"]["parameters"]["mode"] = mode
    if fmi_version:
        for c in comps.values():
            c["fmi_version"] = fmi_version
    solver = comps["column"]["solver"]
    for key, value in (("rtol", rtol), ("method", method), ("loop_iterations", loop_iterations)):
        if value is not None:
            solver[key] = value
    for s in sc["inputs"]:
        if s["type"] == "driver_profile" and release is not None:
            s["t_release"] = release
    if step:
        sc["run"].update(step=step, output_interval=step)
    if stop:
        sc["run"]["stop"] = stop
    sc["metrics"] = []
    return cosim.from_dict(sc, base_dir=SCENARIOS)


@functools.lru_cache(maxsize=None)
def tight_reference(stop=20.0, release=16.0, controller="extended_observer"):
    return reference.simulate(t_end=stop, t_release=release, controller=controller, tire=True, speed=V,
                              rtol=1e-11, atol=1e-13)


def test_all_me_closed_loop_matches_the_reference(fmu_dir):
    """The scenario as shipped: 20 s, CVode rtol 1e-8, omega_sw within 1e-6 of its RMS (CS at 1 ms: 1.85e-3)."""
    r = cosim.run(SCENARIOS / "torque_estimation_me.yaml")
    assert r.status == "ok", r.error
    assert column_rel_rms(r, tight_reference()) <= 1e-6   # measured 5.8e-8


def test_all_me_error_falls_with_the_tolerance(fmu_dir):
    ref = tight_reference(4.0, 3.0)
    errors = [column_rel_rms(cosim.run(eps_scenario(stop=4.0, release=3.0, rtol=rtol)), ref) for rtol in (1e-6, 1e-8)]
    assert errors[1] < errors[0] / 10, errors     # measured 3.5e-6 and 5.8e-8 over 20 s


@pytest.mark.parametrize("method", ["bdf", "lsoda"])
def test_scipy_solvers_match_the_reference(fmu_dir, method):
    r = cosim.run(eps_scenario(stop=1.0, release=0.8, method=method))
    assert column_rel_rms(r, tight_reference(1.0, 0.8)) <= 1e-6   # measured 3.8e-8 (bdf), 2.1e-8 (lsoda) over 1 s


def test_fmi3_me_closed_loop_matches_the_reference(fmu_dir):
    r = cosim.run(eps_scenario(stop=2.0, release=1.5, fmi_version=3))
    assert r.status == "ok", r.error
    assert column_rel_rms(r, tight_reference(2.0, 1.5)) <= 1e-6


def test_undeclared_me_feedthrough_is_resolved(fmu_dir):
    """In ME the ECU's state_feedback mode passes the measurements straight to tau_motor without declaring
    it; the partition sweeps its connections until they settle, so the loop still matches the reference."""
    r = cosim.run(eps_scenario(stop=2.0, release=1.5, base="closed_loop_lqr"))
    assert r.status == "ok", r.error
    assert column_rel_rms(r, tight_reference(2.0, 1.5, "state_feedback")) <= 1e-6


def test_connections_that_do_not_settle_fail_by_name(fmu_dir):
    r = cosim.run(eps_scenario(stop=0.1, loop_iterations=1))
    assert r.status == "failed"
    assert r.error == ("model_exchange at t = 0: the connections among the Model Exchange components column, ecu, "
                       "tire did not settle in 1 sweeps (an algebraic loop)")
    assert r.steps == 0 and len(r.time) == 0


def test_mixed_me_and_cs_converge_first_order(fmu_dir):
    """Column and tire ME, the ECU CS: the ECU's held inputs leave a first-order coupling error."""
    ref = tight_reference(2.0, 1.5)
    errors = [column_rel_rms(cosim.run(eps_scenario(stop=2.0, release=1.5, step=h, rtol=1e-8, ecu="co_simulation")), ref)
              for h in (4e-3, 2e-3, 1e-3)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(1.5 < q < 2.5 for q in ratios), (errors, ratios)


def test_parameter_events_on_me_components_are_refused(ball):
    data = ball_scenario(ball, stop=0.2)
    data["events"] = [{"time": 0.1, "set": "ball.e", "value": 0.5}]
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(data))
    assert str(e.value) == ("events[0].set: 'ball' runs through Model Exchange: events on its parameters are not "
                            "supported, only on its inputs")


def test_an_input_event_on_an_me_component_restarts_the_solver(fmu_dir):
    """tau_driver set to 0 at 0.5 s by an event is the driver profile released at 0.5 s."""
    data = eps_scenario(stop=1.0).data
    data["events"] = [{"time": 0.5, "set": "column.tau_driver", "value": 0.0}]
    r = cosim.run(cosim.from_dict(data, base_dir=SCENARIOS))
    assert r.status == "ok", r.error
    assert column_rel_rms(r, tight_reference(1.0, 0.5)) <= 1e-6


def test_bench_times_the_cs_components_only(fmu_dir):
    b = cosim.bench(eps_scenario(ecu="co_simulation"), steps=200)
    assert list(b["per_fmu_us"]) == ["ecu"] and b["steps"] == 200 and b["master_us"] > 0

"""The EPS closed loop run by the generic master against the monolithic reference (models.reference)."""
import functools
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import column_rel_rms  # noqa: E402

import cosim  # noqa: E402
from models import reference  # noqa: E402
from tests import golden  # noqa: E402

SCENARIOS = Path(__file__).resolve().parents[1] / "cosim" / "scenarios"
V = 10 / 3.6


def _scenario(name, stop=None, release=None, step=1e-3, algorithm="gauss_seidel", tire=False, mode=None):
    with open(SCENARIOS / f"{name}.yaml") as f:
        sc = yaml.safe_load(f)
    if tire and "tire" not in sc["components"]:
        sc["components"]["tire"] = {"block": "LuGreTire"}
        sc["connections"] += [{"from": "column.delta", "to": "tire.delta"},
                              {"from": "column.delta_dot", "to": "tire.delta_dot"},
                              {"from": "tire.tau_load", "to": "column.tau_load"}]
        sc["inputs"].append({"to": "tire.v", "type": "constant", "value": V})
        if mode == "observer_known_inputs":
            sc["connections"].append({"from": "tire.tau_load", "to": "ecu.tau_load_known"})
    if mode:
        sc["components"]["ecu"]["parameters"]["mode"] = mode
    for s in sc["inputs"]:
        if s["type"] == "driver_profile" and release is not None:
            s["t_release"] = release
    sc["run"].update(step=step, output_interval=step, algorithm=algorithm, stop=stop or sc["run"]["stop"])
    sc["metrics"] = []
    return cosim.from_dict(sc, base_dir=SCENARIOS)


@functools.lru_cache(maxsize=None)
def _released_at_4s(controller):
    """The reference of the 6 s runs released at 4 s, shared by the convergence tests."""
    return reference.simulate(t_end=6.0, t_release=4.0, controller=controller)


CLOSED_LOOPS = [("closed_loop_lqr", "state_feedback"), ("closed_loop_observer", "observer_known_inputs"),
                ("torque_estimation", "extended_observer")]


@pytest.mark.parametrize("name,controller", CLOSED_LOOPS)
def test_closed_loop_with_tire_matches_reference_at_1ms(fmu_dir, name, controller):
    """Column + tire (10 km/h) + ECU: omega_sw within 0.5 % RMS of the reference at h = 1 ms."""
    r = cosim.run(_scenario(name, tire=True, mode=controller))
    assert r.ok, r.error
    ref = reference.simulate(t_end=20.0, controller=controller, tire=True, speed=V)
    err = column_rel_rms(r, ref)
    assert err < 0.005, f"{name}: omega_sw RMS error {100 * err:.3f} %"  # measured 0.17-0.21 %
    assert err > 1e-5, "held inputs leave a first-order error: this comparison can fail"


@pytest.mark.parametrize("name,controller", CLOSED_LOOPS[:2])
def test_gauss_seidel_converges_first_order(fmu_dir, name, controller):
    ref = _released_at_4s(controller)
    errs = [column_rel_rms(cosim.run(_scenario(name, stop=6.0, release=4.0, step=h)), ref) for h in (2e-3, 1e-3, 5e-4)]
    assert errs[0] / errs[1] > 1.8 and errs[1] / errs[2] > 1.8, errs


def test_jacobi_converges_for_state_feedback(fmu_dir):
    ref = _released_at_4s("state_feedback")
    errs = [column_rel_rms(cosim.run(_scenario("closed_loop_lqr", stop=6.0, release=4.0, step=h, algorithm="jacobi")), ref)
            for h in (2e-3, 1e-3, 5e-4)]
    assert errs[0] / errs[1] > 1.8 and errs[1] / errs[2] > 1.8, errs


def _metric_runs(name, algorithm):
    scenario = cosim.load_scenario(SCENARIOS / f"{name}.yaml", [f"run.algorithm={algorithm}"])
    return cosim.run(scenario)


@pytest.mark.parametrize("name", ["closed_loop_observer", "torque_estimation"])
def test_observer_loops_run_under_jacobi_at_1ms(fmu_dir, name):
    """Only run.algorithm changes: the master gives our ECU sampling start_of_step (its inputs are the samples at
    the step's start), the form whose observers run to the sample and whose command carries one sample of delay.
    omega_sw stays within 5 % of RMS of the Gauss-Seidel run (measured 0.14 % and 0.16 %), the estimate errors
    within 1.5x (measured at most 1.27x)."""
    gs, jacobi = _metric_runs(name, "gauss_seidel"), _metric_runs(name, "jacobi")
    assert jacobi.ok, jacobi.error
    a, b = gs.values("column.omega_sw"), jacobi.values("column.omega_sw")
    assert np.sqrt(np.mean((a - b) ** 2)) <= 0.05 * np.sqrt(np.mean(a * a))
    errors = [k for k in gs.metrics if k.endswith("rms_error")]
    assert errors and all(jacobi.metrics[k] <= 1.5 * gs.metrics[k] for k in errors), (gs.metrics, jacobi.metrics)


def test_jacobi_observer_loop_converges_first_order(fmu_dir):
    """The start-of-step form under Jacobi against the reference: 0.70, 0.36, 0.18 % at 2, 1, 0.5 ms (Gauss-Seidel:
    0.37, 0.19, 0.096 %). At 4 ms it diverges: one sample of delay on the command is 4 ms, against the LQR's
    fastest pole at -292 1/s."""
    ref = _released_at_4s("observer_known_inputs")
    errs = [column_rel_rms(cosim.run(_scenario("closed_loop_observer", stop=6.0, release=4.0, step=h,
                                               algorithm="jacobi")), ref) for h in (2e-3, 1e-3, 5e-4)]
    assert errs[0] < 0.01 and errs[0] / errs[1] > 1.8 and errs[1] / errs[2] > 1.8, errs


def test_the_end_of_step_form_under_jacobi_diverges(fmu_dir):
    """Why the form follows the exchange: forced to end_of_step under Jacobi, the ECU takes sensors one step old
    for this step's end, and the fast observer loop diverges at 1 ms (before the sampling parameter, every
    Jacobi run of this loop did)."""
    scenario = _scenario("closed_loop_observer", stop=6.0, release=4.0, step=1e-3, algorithm="jacobi")
    scenario.data["components"]["ecu"]["parameters"]["sampling"] = "end_of_step"
    coarse = cosim.run(scenario)
    assert not coarse.ok and "the run diverged" in coarse.error


@pytest.mark.parametrize("block", ["SteeringColumn", "LuGreTire", "EpsEcu"])
def test_built_blocks_are_drop_ins_for_their_contracts(fmu_dir, block):
    check = cosim.check_block(block, fmu_dir / "python" / f"{block}.fmu")
    assert check.verdict == "drop-in" and check.notes == [], (check.rows, check.notes)
    assert check.met == list(check.profiles)   # every profile of the contract


def test_golden_check_detects_a_changed_design(fmu_dir):
    columns, rows = golden.run_decimated("closed_loop_lqr", overrides={"components.ecu.design.args.q1": 4.0})
    assert max(golden.deviation("closed_loop_lqr", columns, rows).values()) > 1


def test_a_diverging_closed_loop_stops_as_failed(fmu_dir):
    """At 10 ms the sampled LQR is unstable; run.abort_above turns the blow-up into a failure."""
    r = cosim.run(SCENARIOS / "closed_loop_lqr.yaml", overrides={"run.step": 0.01, "run.output_interval": 0.01})
    assert r.status == "failed"
    assert "magnitude above run.abort_above = 1e+06 (the run diverged)" in r.error
    assert r.time[-1] < 2.0 and len(r.time) > 5, "rows up to the divergence are kept"

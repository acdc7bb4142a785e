"""The EPS closed loop run by the generic master against the monolithic reference (models.reference)."""
import functools
import sys
from pathlib import Path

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


def test_jacobi_observer_loop_converges_only_at_small_steps(fmu_dir):
    """Under Jacobi the ECU reads sensors one step old: the fast observer loop fails at 1 ms
    (documented), and converges as the step shrinks below 0.5 ms."""
    ref = _released_at_4s("observer_known_inputs")
    coarse = cosim.run(_scenario("closed_loop_observer", stop=6.0, release=4.0, step=1e-3, algorithm="jacobi"))
    assert not coarse.ok and "the run diverged" in coarse.error
    errs = [column_rel_rms(cosim.run(_scenario("closed_loop_observer", stop=6.0, release=4.0, step=h,
                                         algorithm="jacobi")), ref) for h in (2.5e-4, 1.25e-4)]
    assert errs[1] < errs[0] < 0.01, errs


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

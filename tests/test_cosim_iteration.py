"""Iterated coupling (run.iterate_loops): the driver-arm loop solved at every step matches the column with the
arm's inertia added; refusals and a non-converging loop name the loop."""
import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import column_rel_rms, fixture_fmus  # noqa: E402

import cosim  # noqa: E402
from cosim.errors import ScenarioError  # noqa: E402
from cosim.results import summary  # noqa: E402
from models import reference  # noqa: E402
from models.column import ColumnParams  # noqa: E402

SCENARIOS = Path(__file__).resolve().parents[1] / "cosim" / "scenarios"
SHIPPED = SCENARIOS / "driver_arm_loop.yaml"


def _loop(**run):
    sc = yaml.safe_load(SHIPPED.read_text())
    sc["run"].update(run)
    sc["run"] = {k: v for k, v in sc["run"].items() if v is not None}
    return cosim.from_dict(sc, base_dir=SCENARIOS)


def test_the_driver_arm_loop_matches_the_column_with_the_arm_inertia_added(fmu_dir):
    sc = yaml.safe_load(SHIPPED.read_text())
    j_arm = sc["components"]["driver"]["parameters"]["J_arm"]
    release = sc["inputs"][0]["t_release"]
    heavier = dataclasses.replace(ColumnParams(), Jv=ColumnParams().Jv + j_arm)
    ref = reference.simulate(t_end=sc["run"]["stop"], dt_out=0.01, column_params=heavier, t_release=release)
    errors = {}
    for h in (1e-3, 5e-4):
        r = cosim.run(_loop(step=h))
        assert r.ok, r.error
        stats = r.iteration
        assert stats["unknowns"] and stats["worst_residual"] <= stats["tolerance"]
        assert stats["steps"] == r.steps and stats["iterations"] >= r.steps - 1   # it did iterate
        errors[h] = (column_rel_rms(r, ref, "theta_sw"), column_rel_rms(r, ref, "omega_sw"))
    theta, omega = errors[1e-3]
    assert theta < 2e-3 and omega < 0.03, errors      # measured 0.083 % and 1.29 % at 1 ms
    assert errors[1e-3][0] / errors[5e-4][0] > 1.8    # held inputs: first order toward the analytic answer
    assert errors[1e-3][1] / errors[5e-4][1] > 1.8
    assert "iterate_loops" in summary(r)


def test_without_iteration_the_loop_is_refused_or_diverges(fmu_dir):
    with pytest.raises(ScenarioError, match=r"algebraic loop .*driver.tau_driver.*run\.iterate_loops"):
        cosim.run(_loop(iterate_loops=None))
    jacobi = cosim.run(_loop(iterate_loops=None, algorithm="jacobi"))   # J_arm > Jv: the delayed loop blows up
    assert jacobi.status == "failed" and "diverged" in jacobi.error


def test_a_loop_that_does_not_converge_fails_naming_its_variables(fmu_dir):
    r = cosim.run(_loop(iterate_loops={"tolerance": 1e-15, "max_iterations": 1}))
    assert r.status == "failed"
    assert "run.iterate_loops at t = 0.001:" in r.error    # the step from t = 0 starts at rest: no residual and "did not converge in 1 iterations" in r.error
    assert "driver.tau_driver -> column.tau_driver" in r.error and "column.alpha_sw -> driver.alpha_sw" in r.error
    assert len(r.time) >= 1                    # the rows up to the failure are kept


def test_refusals_name_the_key_or_the_fmu():
    fmus = fixture_fmus()
    gains = {"components": {"g1": {"fmu": str(fmus["gain"])}, "g2": {"fmu": str(fmus["gain"])}},
             "connections": [{"from": "g1.y", "to": "g2.u"}, {"from": "g2.y", "to": "g1.u"}],
             "run": {"stop": 0.1, "step": 0.01, "iterate_loops": {"scheme": "rollback"}}}
    with pytest.raises(ScenarioError, match=r"components\.g\d: .*canGetAndSetFMUstate"):
        cosim.validate(cosim.from_dict(gains))
    gains["run"]["algorithm"] = "jacobi"
    with pytest.raises(ScenarioError, match=r"run\.iterate_loops: iterates Gauss-Seidel steps"):
        cosim.validate(cosim.from_dict(gains))
    gains["run"]["iterate_loops"] = {}    # auto: at the communication point, which needs no FMU state
    plan = cosim.validate(cosim.from_dict(gains))
    assert [scheme for _, scheme, _ in plan.iterate_loops.schemes] == ["communication_point"]
    lags = {"components": {"p": {"fmu": str(fmus["lag"])}, "q": {"fmu": str(fmus["lag"])}},
            "connections": [{"from": "p.y", "to": "q.u"}, {"from": "q.y", "to": "p.u"}],
            "run": {"stop": 0.1, "step": 0.01, "iterate_loops": {}}}
    with pytest.raises(ScenarioError, match=r"run\.iterate_loops: the scenario has no algebraic loop"):
        cosim.validate(cosim.from_dict(lags))


def _stateless_arm_loop(**run):
    """driver_arm_loop with ACME's stateless arm (tests/vendor/acme_arm.py, no canGetAndSetFMUstate) as the driver."""
    sys.path.insert(0, str(Path(__file__).parent / "vendor"))
    from kit import timed_fmus
    sc = yaml.safe_load(SHIPPED.read_text())
    j_arm = sc["components"]["driver"]["parameters"]["J_arm"]
    sc["components"]["driver"] = {"fmu": str(timed_fmus()["arm"]), "parameters": {"ArmInertia_kgm2": j_arm}}
    sc["connections"] = [{"from": "driver.WheelTq_Nm", "to": "column.tau_driver"},
                         {"from": "column.alpha_sw", "to": "driver.WheelAcc_radps2"}]
    sc["inputs"][0]["to"] = "driver.MuscleTq_Nm"
    sc["run"]["outputs"] = ["driver.MuscleTq_Nm", "driver.WheelTq_Nm", "column.theta_sw", "column.omega_sw",
                            "column.alpha_sw"]
    sc["run"].update(run)
    sc["run"] = {k: v for k, v in sc["run"].items() if v is not None}
    return cosim.from_dict(sc, base_dir=SCENARIOS)


def test_a_stateless_arm_closes_the_loop_at_the_communication_point(fmu_dir):
    """ACME's arm cannot save its state, so the loop is solved at each communication point, before anyone steps, by
    setting inputs and reading outputs (Newton; one iteration per point): it matches the column with Jv + J_arm,
    first order like the rollback scheme (measured theta_sw 0.18 %, omega_sw 0.84 % at 1 ms; rollback 0.083 % and
    1.29 %). Jacobi gives the same run, to the loop's tolerance: the arm has no state and the loop is consistent
    before every step."""
    sc = yaml.safe_load(SHIPPED.read_text())
    j_arm = sc["components"]["driver"]["parameters"]["J_arm"]
    heavier = dataclasses.replace(ColumnParams(), Jv=ColumnParams().Jv + j_arm)
    ref = reference.simulate(t_end=sc["run"]["stop"], dt_out=0.01, column_params=heavier,
                             t_release=sc["inputs"][0]["t_release"])
    plan = cosim.validate(_stateless_arm_loop())
    assert plan.iterate_loops.schemes == [(
        ["driver.WheelTq_Nm -> column.tau_driver", "column.alpha_sw -> driver.WheelAcc_radps2"],
        "communication_point", "driver (acme_arm.fmu) cannot save its state")]
    errors = {}
    for h in (1e-3, 5e-4):
        r = cosim.run(_stateless_arm_loop(step=h))
        assert r.ok, r.error
        stats = r.iteration
        assert stats["scheme"] == "communication_point" and stats["points"] == r.steps + 1
        assert stats["iterations"] >= r.steps and stats["worst_residual"] <= stats["tolerance"]
        errors[h] = (column_rel_rms(r, ref, "theta_sw"), column_rel_rms(r, ref, "omega_sw"))
    theta, omega = errors[1e-3]
    assert theta < 3e-3 and omega < 0.03, errors
    assert errors[1e-3][0] / errors[5e-4][0] > 1.8 and errors[1e-3][1] / errors[5e-4][1] > 1.8, errors
    jacobi = cosim.run(_stateless_arm_loop(algorithm="jacobi"))
    gauss = cosim.run(_stateless_arm_loop())
    assert jacobi.ok and np.max(np.abs(jacobi.data - gauss.data), axis=0).tolist() <= \
        (1e-8 * np.max(np.abs(gauss.data), axis=0)).tolist()
    with pytest.raises(ScenarioError, match=r"components\.driver: acme_arm\.fmu does not declare canGetAndSetFMUstate"):
        cosim.validate(_stateless_arm_loop(iterate_loops={"scheme": "rollback"}))


def test_a_loop_its_unknowns_do_not_determine_fails_naming_it(fmu_dir):
    """An arm inertia of -Jv makes the loop's Jacobian singular: F(x) = G(x) - x has slope -J_arm/Jv - 1 = 0."""
    scenario = _stateless_arm_loop()
    scenario.data["components"]["driver"]["parameters"]["ArmInertia_kgm2"] = -0.025
    r = cosim.run(scenario)
    assert r.status == "failed" and "has a singular Jacobian: its unknowns do not determine it" in r.error
    assert "driver.WheelTq_Nm -> column.tau_driver" in r.error and len(r.time) >= 1   # the rows so far are kept

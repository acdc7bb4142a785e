"""Step control with rollback (run.step_control): fewer macro steps at the fixed 1 ms run's accuracy, rolled-back
steps leave no trace, discarded steps are retried smaller, FMUs that cannot save their state are refused."""
import sys
from ctypes import c_double, c_uint
from pathlib import Path

import numpy as np
import pytest
import yaml

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import column_rel_rms, fixture_fmus, run_cli, write_scenario  # noqa: E402

import cosim  # noqa: E402
from cosim.errors import ScenarioError  # noqa: E402
from cosim.results import summary  # noqa: E402
from cosim.instance import Instance  # noqa: E402
from cosim.step_control import Snapshot  # noqa: E402
from models import reference  # noqa: E402

SCENARIOS = Path(__file__).resolve().parents[1] / "cosim" / "scenarios"
STOP, RELEASE, EVERY = 6.0, 4.0, 0.01


def _lqr(step, control=None):
    with open(SCENARIOS / "closed_loop_lqr_step_control.yaml") as f:
        sc = yaml.safe_load(f)
    for s in sc["inputs"]:
        s["t_release"] = RELEASE
    sc["run"].update(stop=STOP, step=step, output_interval=EVERY)
    sc["run"].pop("step_control")
    if control:
        sc["run"]["step_control"] = control
    else:   # the fixed-step run it is measured against holds its inputs too, as step control does
        sc["run"]["input_derivatives"] = 0
    sc["metrics"] = []
    return cosim.from_dict(sc, base_dir=SCENARIOS)


def test_step_control_reaches_the_fixed_1ms_accuracy_in_fewer_macro_steps(fmu_dir):
    ref = reference.simulate(t_end=STOP, dt_out=EVERY, t_release=RELEASE, controller="state_feedback")
    fixed = cosim.run(_lqr(1e-3))
    shipped = yaml.safe_load((SCENARIOS / "closed_loop_lqr_step_control.yaml").read_text())["run"]["step_control"]
    controlled = cosim.run(_lqr(2.5e-4, shipped))
    assert fixed.ok and controlled.ok, (fixed.error, controlled.error)
    stats = controlled.step_control
    err_fixed, err_controlled = column_rel_rms(fixed, ref), column_rel_rms(controlled, ref)
    assert np.allclose(controlled.time, fixed.time, rtol=0, atol=1e-9)   # recorded on the same 10 ms grid
    assert err_controlled <= err_fixed, (err_controlled, err_fixed)
    assert stats["steps_taken"] == controlled.steps
    assert stats["steps_taken"] + stats["steps_rejected"] < 0.8 * fixed.steps, (stats, fixed.steps)
    assert stats["smallest_step"] >= 2.5e-4 - 1e-12 and stats["largest_step"] <= 0.01 + 1e-12
    assert stats["largest_step"] > 1e-3     # it did take steps longer than the fixed run's


def _started(component, inputs):
    """A fresh instance of `component` in step mode with `inputs` ({variable: value}) set."""
    inst = Instance(component)
    inst.instantiate()
    if component.parameters:
        inst.set_values(dict(component.parameters))
    inst.setup(0.0, 1.0)
    inst.exit_initialization()
    inst.set_values(inputs)
    return inst


def _fingerprint(inst):
    """Every Real variable's value and the serialized FMU state, bytes for bytes."""
    variables = [v for v in inst.info.model_description.modelVariables if v.type in ("Real", "Float64")]
    n = len(variables)
    vr, values = (c_uint * n)(*[v.valueReference for v in variables]), (c_double * n)()
    if inst.version == 2:
        inst.check("fmi2GetReal", inst.raw("fmi2GetReal")(inst.handle, vr, n, values))
        blob = bytes(inst.fmu.serializeFMUstate(inst.fmu.getFMUstate()))
    else:
        inst.check("fmi3GetFloat64", inst.raw("fmi3GetFloat64")(inst.handle, vr, n, values, n))
        blob = bytes(inst.fmu.serializeFMUState(inst.fmu.getFMUState()))
    return np.array(values).tobytes(), blob


@pytest.mark.parametrize("version", [2, 3])
def test_a_rolled_back_step_leaves_bit_identical_states(fmu_dir, version):
    """Instance a takes a 50 ms step, is restored and takes 1 ms; instance b takes only the 1 ms step."""
    components = cosim.build_plan(_lqr_fmi(version)).components
    for name, inputs in (("column", {"tau_driver": 0.7, "tau_motor": -0.3}),
                         ("ecu", {"omega_sw_meas": 0.4, "omega_s_meas": 0.9, "torsion_meas": 0.01,
                                  "tau_torsion_meas": 0.2})):
        comp = components[name]
        a, b = _started(comp, inputs), _started(comp, inputs)
        try:
            for inst in (a, b):   # a common history first
                assert inst.stepper(1e-3)(0.0) == 0
            snapshot = Snapshot([a], np.zeros(1))
            snapshot.save(1e-3)
            assert a.stepper([0.05])(1e-3) == 0
            assert _fingerprint(a) != _fingerprint(b)      # the rejected step changed a
            snapshot.restore(1e-3)
            for inst in (a, b):
                assert inst.stepper([1e-3])(1e-3) == 0
            assert _fingerprint(a) == _fingerprint(b)
            snapshot.free()
        finally:
            a.close()
            b.close()


def _lqr_fmi(version):
    """The shipped step-control scenario with native blocks of FMI `version`."""
    with open(SCENARIOS / "closed_loop_lqr_step_control.yaml") as f:
        sc = yaml.safe_load(f)
    for comp in sc["components"].values():
        comp["fmi_version"] = version
    return cosim.from_dict(sc, base_dir=SCENARIOS)


def _picky_scenario(fmus, **run):
    return {"components": {"lag": {"fmu": str(fmus["picky"]), "parameters": {"a": 2.0, "longest_step": 0.025}}},
            "inputs": [{"to": "lag.u", "type": "constant", "value": 1.0}],
            "run": {"stop": 1.0, "step": 0.01, "output_interval": 0.1, **run}}


def test_a_discarding_fmu_runs_to_the_end_under_step_control():
    fmus = fixture_fmus()
    fixed = cosim.run(_picky_scenario(fmus, step=0.05))
    assert fixed.status == "failed" and "fmi2DoStep returned discard" in fixed.error   # it does discard
    r = cosim.run(_picky_scenario(fmus, step_control={"tolerance": 1e-3, "max_step": 0.1}))
    assert r.ok, r.error
    stats = r.step_control
    assert stats["discards_retried"] > 0 and stats["largest_step"] <= 0.025 + 1e-12
    assert summary(r)["step_control"] == stats          # what metrics.json reports
    assert r.time[-1] == pytest.approx(1.0)
    exact = 1.0 - np.exp(-2.0 * r.time)      # exact for a constant input, whatever the steps
    assert np.max(np.abs(r.values("lag.y") - exact)) < 1e-12


def test_an_fmu_that_cannot_save_its_state_is_refused_before_the_run():
    fmus = fixture_fmus()
    sc = {"components": {"plain": {"fmu": str(fmus["lag"])}},
          "inputs": [{"to": "plain.u", "type": "constant", "value": 1.0}],
          "run": {"stop": 1.0, "step": 0.01, "step_control": {"tolerance": 1e-3}}}
    with pytest.raises(ScenarioError, match=r"components\.plain: .*canGetAndSetFMUstate"):
        cosim.run(sc)


@pytest.mark.parametrize("control,key", [({"tolerance": 1e-3, "min_step": 0.015}, "min_step"),
                                         ({"tolerance": 1e-3, "max_step": 0.2}, "max_step"),
                                         ({"tolerance": 1e-3, "min_step": 0.05, "max_step": 0.02}, "min_step")])
def test_bad_step_bounds_name_the_key(control, key):
    fmus = fixture_fmus()
    with pytest.raises(ScenarioError, match=rf"run\.step_control\.{key}"):
        cosim.run(_picky_scenario(fmus, step_control=control))


def test_cli_refuses_a_schema_violation_with_exit_2(tmp_path):
    fmus = fixture_fmus()
    path = write_scenario(tmp_path, yaml.safe_dump(_picky_scenario(fmus, step_control={"max_step": 0.1})))
    r = run_cli("validate", path)
    assert r.returncode == 2 and "tolerance" in r.stderr + r.stdout and "Traceback" not in r.stderr

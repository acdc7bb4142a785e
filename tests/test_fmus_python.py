"""The pythonfmu FMUs: validity, port contracts, agreement with models/, state, errors, isolation."""
import math

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmus.contracts_io import load_contract
from models import reference
from models.tire import KMH, TireModel, TireParams
from tests.fmu_helpers import Slave, simulate as simulate_fmu

BLOCKS = ("SteeringColumn", "LuGreTire", "EpsEcu")


@pytest.mark.parametrize("block", BLOCKS)
def test_fmpy_validate_reports_no_problem(python_fmus, block):
    assert validate_fmu(str(python_fmus[block])) == []


@pytest.mark.parametrize("block", BLOCKS)
def test_ports_match_the_contract_exactly(python_fmus, block):
    md = read_model_description(str(python_fmus[block]))
    contract = load_contract(block)
    by_name = {v.name: v for v in md.modelVariables}
    for causality in ("input", "output"):
        declared = {p["name"]: p["unit"] for p in contract[causality + "s"]}
        actual = {v.name: v.unit for v in md.modelVariables if v.causality == causality}
        assert actual == declared, f"{block} {causality}s differ from the contract"
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        assert v.description, f"{block}.{v.name} has no description"
        if v.type == "Real":
            assert v.unit in units, f"{block}.{v.name} has no defined unit"
        else:
            assert v.declaredType is not None and v.declaredType.items
    outputs = [u.variable.name for u in md.outputs]
    initial = [u.variable.name for u in md.initialUnknowns]
    assert outputs == initial == [p["name"] for p in contract["outputs"]]
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.needsExecutionTool is False   # the model runs inside the FMU (docs/model.md)
    assert float(md.defaultExperiment.stepSize) == 0.001
    assert by_name[contract["inputs"][0]["name"]].variability == "continuous"


def test_declared_feedthrough(python_fmus):
    md = read_model_description(str(python_fmus["SteeringColumn"]))
    deps = {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs}
    assert deps["alpha_sw"] == ["tau_driver"]
    assert all(deps[n] == [] for n in deps if n != "alpha_sw")


def _release_input(t_end, t_rel, h):
    t = np.round(np.arange(0, t_end + h / 2, h), 9)
    tau = np.where(t < t_rel, 1.0, 0.0)
    return np.array(list(zip(t, tau)), dtype=[("time", float), ("tau_driver", float)])


def test_column_free_ringing_matches_reference(python_fmus):
    h = 1e-3
    r = simulate_fmu(str(python_fmus["SteeringColumn"]), input=_release_input(3.0, 1.0, h), output_interval=h,
                     stop_time=3.0, output=["omega_sw", "theta_sw", "tau_torsion"])
    ref = reference.simulate(t_end=3.0, driver=lambda t: 1.0 if t < 1.0 else 0.0, breakpoints=[1.0])
    # piecewise-constant input: the exact step is exact, only the solver tolerance remains
    for name in ("omega_sw", "theta_sw", "tau_torsion"):
        got = np.interp(ref.t, r["time"], r[name])
        assert np.max(np.abs(got - ref[name])) < 1e-6 * np.max(np.abs(ref[name])) + 1e-9, name


def test_tire_torque_matches_models(python_fmus):
    h, v = 1e-3, 20 * KMH
    t = np.round(np.arange(0, 3 + h / 2, h), 9)
    delta = 0.02 * np.sin(2 * np.pi * 0.5 * t)
    ddot = 0.02 * 2 * np.pi * 0.5 * np.cos(2 * np.pi * 0.5 * t)
    inp = np.array(list(zip(t, delta, ddot, np.full_like(t, v))),
                   dtype=[("time", float), ("delta", float), ("delta_dot", float), ("v", float)])
    r = simulate_fmu(str(python_fmus["LuGreTire"]), input=inp, output_interval=h, stop_time=3.0,
                     output=["tau_load", "M_sa", "M_st", "beta"])
    tire = TireModel(TireParams())
    z = np.zeros(3)
    expect = [tire.outputs(z, delta[0], ddot[0], v)["tau_load"]]
    for i in range(len(t) - 1):  # fmpy samples the outputs before it applies the next inputs
        z = tire.step(z, delta[i], ddot[i], v, h)
        expect.append(tire.outputs(z, delta[i], ddot[i], v)["tau_load"])
    np.testing.assert_allclose(r["tau_load"], expect, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(r["tau_load"], r["M_sa"] + r["M_st"], atol=1e-12)
    assert np.abs(r["M_st"]).max() > 1 and np.abs(r["M_sa"]).max() > 0.1


def _replay(path, ref, signals, mode, t_end):
    """Recorded sensors fed as the ECU sees them under Gauss-Seidel: those at the end of each cycle (sampling
    end_of_step, 2)."""
    names = list(signals)
    inp = np.array(list(zip(ref.t[:-1], *(ref[signals[n]][1:] for n in names))),
                   dtype=[("time", float)] + [(n, float) for n in names])
    return simulate_fmu(str(path), input=inp, output_interval=1e-3, stop_time=t_end - 1e-3,
                        start_values={"mode": mode, "sampling": 2},
                        output=["tau_motor", "tau_driver_hat", "tau_load_hat", "omega_sw_hat"])


def _rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def test_ecu_replays_recorded_plant_signals_state_feedback(python_fmus):
    """Mode state_feedback on recorded states: u = -K x exactly; torque estimates track the truth."""
    ref = reference.simulate(t_end=6.0, t_release=4.0, tire=True, speed=10 * KMH, controller="state_feedback")
    sensors = {"omega_sw_meas": "omega_sw", "omega_s_meas": "omega_s", "torsion_meas": "torsion",
               "tau_torsion_meas": "tau_torsion"}
    r = _replay(python_fmus["EpsEcu"], ref, sensors, 2, 6.0)
    np.testing.assert_allclose(r["tau_motor"][1:], ref["tau_motor"][1:len(r)], rtol=1e-6, atol=1e-9)
    keep = ref.t[:len(r)] > 0.2
    for hat, true in (("tau_driver_hat", "tau_driver"), ("tau_load_hat", "tau_load")):
        err = _rms(r[hat][keep] - ref[true][:len(r)][keep])
        assert err < 0.2, f"{hat}: RMS error {err:.3f} N.m"  # measured 0.17 (release transient) / 0.07


def test_ecu_replays_recorded_plant_signals_open_loop_estimation(python_fmus):
    """Mode off (u = 0) on an open-loop recording: the extended observer still estimates both torques."""
    ref = reference.simulate(t_end=6.0, t_release=4.0, tire=True, speed=10 * KMH)
    r = _replay(python_fmus["EpsEcu"], ref, {"omega_s_meas": "omega_s", "tau_torsion_meas": "tau_torsion"}, 1, 6.0)
    assert np.all(r["tau_motor"] == 0)
    keep = ref.t[:len(r)] > 0.2
    for hat, true in (("tau_driver_hat", "tau_driver"), ("tau_load_hat", "tau_load")):
        err = _rms(r[hat][keep] - ref[true][:len(r)][keep])
        assert err < 0.1, f"{hat}: RMS error {err:.3f} N.m"  # measured 0.081 / 0.070
    err = _rms(r["omega_sw_hat"][keep] - ref["omega_sw"][:len(r)][keep]) / _rms(ref["omega_sw"])
    assert err < 0.06  # measured 5.3 %, mostly the 11 Hz ringing after the release


def _column_omega(path, h, tau_of_t, t_end=4.0):
    t = np.round(np.arange(0, t_end + h / 2, h), 9)
    inp = np.array(list(zip(t, tau_of_t(t))), dtype=[("time", float), ("tau_driver", float)])
    r = simulate_fmu(str(path), input=inp, output_interval=h, stop_time=t_end, output=["omega_sw"])
    grid = np.round(np.arange(0, t_end, 0.01), 9)
    return np.interp(grid, r["time"], r["omega_sw"])


def test_column_integration_does_not_depend_on_step_size(python_fmus):
    """Inputs held on a 10 ms grid: 1 ms and 10 ms steps give the same outputs (exact stepping)."""
    held = lambda t: np.sin(2 * np.pi * 0.5 * np.floor(t / 0.01 + 1e-9) * 0.01)
    fine, coarse = (_column_omega(python_fmus["SteeringColumn"], h, held) for h in (1e-3, 1e-2))
    np.testing.assert_allclose(fine, coarse, rtol=0, atol=1e-10 * np.abs(fine).max())


def test_column_smooth_input_step_size_error_is_the_input_hold(python_fmus):
    """Smooth input: the only step-size effect is the hold, a lag of h/2: relative error <= pi f dh."""
    f = 0.5
    smooth = lambda t: np.sin(2 * np.pi * f * t)
    fine, coarse = (_column_omega(python_fmus["SteeringColumn"], h, smooth) for h in (1e-3, 1e-2))
    err = np.sqrt(np.mean((fine - coarse) ** 2)) / np.sqrt(np.mean(fine ** 2))
    assert err < 1.1 * np.pi * f * (1e-2 - 1e-3)
    assert err > 0.5 * np.pi * f * (1e-2 - 1e-3), "the hold lag is there, so this test can fail"


ROUND_TRIP_INPUTS = {
    "SteeringColumn": {"tau_driver": 0.8, "tau_motor": 0.1},
    "LuGreTire": {"delta": 0.01, "delta_dot": 0.05, "v": 3.0},
    "EpsEcu": {"omega_s_meas": 0.3, "tau_torsion_meas": 0.5},
}


@pytest.mark.parametrize("block", BLOCKS)
@pytest.mark.parametrize("serialize", [False, True])
def test_state_round_trip_restores_internal_state(python_fmus, block, serialize):
    s = Slave(python_fmus[block])
    try:
        s.init()
        outs = [v.name for v in s.md.modelVariables if v.causality == "output"]
        for k, v in ROUND_TRIP_INPUTS[block].items():
            s.set(k, v)
        for i in range(50):
            s.fmu.doStep(i * 1e-3, 1e-3)
        state = s.fmu.getFMUstate()
        if serialize:
            blob = s.fmu.serializeFMUstate(state)
            s.fmu.freeFMUstate(state)
        first = []
        for i in range(50, 80):
            s.fmu.doStep(i * 1e-3, 1e-3)
            first.append(s.get(*outs))
        if serialize:
            state = s.fmu.deSerializeFMUstate(blob)
        s.fmu.setFMUstate(state)
        again = []
        for i in range(50, 80):
            s.fmu.doStep(i * 1e-3, 1e-3)
            again.append(s.get(*outs))
        assert np.array_equal(first, again)
        assert np.any(np.array(first) != 0)
    finally:
        s.free()


BAD_PARAMETERS = [("SteeringColumn", "Jv", -1.0), ("SteeringColumn", "k", 0.0), ("SteeringColumn", "Bm", -0.1),
                  ("LuGreTire", "r", 0.0), ("LuGreTire", "zeta_R", 0.5), ("LuGreTire", "sigma1y", -1.0),
                  ("EpsEcu", "Jm", -1e-3), ("EpsEcu", "N2", 0.0)]

# pythonfmu turns Python exceptions into fmi2Fatal and then destabilises the process, so these FMUs
# refuse bad input without raising: an error is logged naming the variable and doStep returns Discard.
DISCARD = r"fmi2DoStep failed with status 2 \(discard\)"


def _errors(s):
    return [m for status, m in s.messages if status >= 3]


@pytest.mark.parametrize("block,name,value", BAD_PARAMETERS)
def test_bad_parameter_fails_initialization_naming_it(python_fmus, block, name, value):
    s = Slave(python_fmus[block])
    try:
        s.set(name, value)
        s.init()
        # refused when set (declared min) or at exitInitializationMode (the models' validation)
        assert any(name in m and "must" in m for m in _errors(s)), s.messages
        with pytest.raises(FMICallException, match=DISCARD):
            s.fmu.doStep(0.0, 1e-3)
        assert any("step refused" in m and name in m for m in _errors(s))
    finally:
        s.free()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_refused_and_the_instance_stays_usable(python_fmus, value):
    s = Slave(python_fmus["SteeringColumn"])
    try:
        s.init()
        s.set("tau_driver", 1.0)
        s.set("tau_driver", value)
        assert any("tau_driver" in m and "must be finite" in m for m in _errors(s))
        with pytest.raises(FMICallException, match=DISCARD):
            s.fmu.doStep(0.0, 1e-3)
        s.set("tau_driver", 1.0)  # a valid value mends it
        s.fmu.doStep(0.0, 1e-3)
        assert s.get("omega_sw") > 0
    finally:
        s.free()


@pytest.mark.parametrize("h", [0.0, -1e-3])
def test_non_positive_step_is_discarded(python_fmus, h):
    s = Slave(python_fmus["LuGreTire"])
    try:
        s.init()
        with pytest.raises(FMICallException, match=DISCARD):
            s.fmu.doStep(0.0, h)
        assert any(f"communication step {h}: must be > 0" in m for m in _errors(s))
        s.fmu.doStep(0.0, 1e-3)
    finally:
        s.free()


def test_enumeration_out_of_range_and_fixed_parameter_after_init_are_refused(python_fmus):
    s = Slave(python_fmus["EpsEcu"])
    try:
        s.set("mode", 7)
        assert any("mode = 7: must be 1..6" in m for m in _errors(s))
        s.set("mode", 2)
        s.init()
        s.set("Jv", 0.03)
        assert any("Jv: fixed parameter cannot change after initialization" in m for m in _errors(s))
        with pytest.raises(FMICallException, match=DISCARD):
            s.fmu.doStep(0.0, 1e-3)
    finally:
        s.free()


def test_two_instances_stay_independent_and_all_blocks_share_a_process(python_fmus):
    a, b = Slave(python_fmus["SteeringColumn"], "a"), Slave(python_fmus["SteeringColumn"], "b")
    tire, ecu = Slave(python_fmus["LuGreTire"], "t"), Slave(python_fmus["EpsEcu"], "e")
    try:
        for s in (a, b, tire, ecu):
            s.init()
        a.set("tau_driver", 1.0)
        b.set("tau_driver", -2.0)
        for i in range(100):
            a.fmu.doStep(i * 1e-3, 1e-3)
            b.fmu.doStep(i * 1e-3, 1e-3)
        wa, wb = a.get("omega_sw"), b.get("omega_sw")
        assert wa > 0 and wb == pytest.approx(-2 * wa, rel=1e-12)
        tire.set("v", 5.0)
        tire.set("delta_dot", 0.1)
        tire.fmu.doStep(0, 1e-3)
        assert tire.get("M_st") < 0
        ecu.set("omega_s_meas", 0.1)
        for i in range(2):   # sampling start_of_step: the sample at t = 0 enters the estimate one step later
            ecu.fmu.doStep(i * 1e-3, 1e-3)
        assert ecu.get("omega_s_hat") != 0
    finally:
        for s in (a, b, tire, ecu):
            s.free()


def test_build_is_deterministic(tmp_path):
    import build
    outs = []
    for name in ("a", "b"):
        assert build.main(["--out", str(tmp_path / name), "--backend", "python", "--no-validate"]) == 0
        outs.append({p.name: p.read_bytes() for p in sorted((tmp_path / name / "python").glob("*.fmu"))})
    assert sorted(outs[0]) == ["DriverArm.fmu", "EpsEcu.fmu", "LuGreTire.fmu", "SteeringColumn.fmu"]
    assert outs[0] == outs[1]


def test_outputs_follow_the_initial_state_during_initialization(python_fmus):
    s = Slave(python_fmus["SteeringColumn"], start={"theta_sw_0": 0.1})
    try:
        s.fmu.setupExperiment(startTime=0)
        s.fmu.enterInitializationMode()
        assert s.get("theta_sw") == 0.1 and s.get("tau_torsion") == pytest.approx(10.0)
        s.fmu.exitInitializationMode()
    finally:
        s.free()


def test_ecu_declares_the_known_torque_pass_through(python_fmus):
    md = read_model_description(str(python_fmus["EpsEcu"]))
    deps = {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs}
    assert deps["tau_driver_hat"] == ["tau_driver_known"] and deps["tau_load_hat"] == ["tau_load_known"]
    assert deps["tau_motor"] == [] and deps["omega_sw_hat"] == []


def test_input_below_its_declared_minimum_is_refused(python_fmus):
    s = Slave(python_fmus["LuGreTire"])
    try:
        s.init()
        s.set("v", -1.0)
        assert any("LuGreTire.v = -1.0: must be >= 0.0" in m for m in _errors(s))
    finally:
        s.free()

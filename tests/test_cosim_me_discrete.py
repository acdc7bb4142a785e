"""Model Exchange discrete inputs are set in event mode (enter event mode, set, update discrete states, back to
continuous time), from signals and from events; the fixture (tests/fixtures/cosim_fixture_types.c) refuses a
discrete input set in continuous-time mode, as FMI requires, and integrates x' = Float64_continuous_input +
Float64_discrete_input. Compared with the closed form and with fmpy.simulate_fmu."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import types_fixture  # noqa: E402

import cosim  # noqa: E402


@pytest.fixture(scope="module", params=[2, 3])
def types(request):
    fmu = types_fixture(request.param)
    if fmu is None:
        pytest.skip("no C compiler for the fixture")
    return request.param, fmu


def scenario(fmu):
    return {"components": {"m": {"fmu": str(fmu), "interface": "model_exchange"}},
            "inputs": [{"to": "m.Float64_discrete_input", "type": "step", "height": 2.0, "start_time": 0.55},
                       {"to": "m.Float64_continuous_input", "type": "constant", "value": 1.0},
                       {"to": "m.Int32_input", "type": "step", "height": 7, "start_time": 0.3}],
            "events": [{"time": 1.2, "set": "m.Float64_discrete_input", "value": -1.0},
                       {"time": 1.5, "set": "m.Boolean_input", "value": True}],
            "run": {"stop": 2.0, "step": 0.1,
                    "outputs": ["m.integral", "m.Float64_discrete_output", "m.Int32_output", "m.Boolean_output",
                                "m.Float64_discrete_input"]}}


def closed_form(t):
    """x(t) with x' = 1 + d, d = 0, then 2 from 0.55 (the signal's step, between two communication points), then
    -1 from the event at 1.2."""
    return t + 2.0 * np.clip(np.minimum(t, 1.2) - 0.55, 0.0, None) - np.clip(t - 1.2, 0.0, None)


def test_discrete_inputs_from_signals_and_events_are_set_in_event_mode(types):
    version, fmu = types
    r = cosim.run(scenario(fmu))
    assert r.status == "ok", r.error   # a discrete input set in continuous-time mode would fail the run
    t = r.time
    np.testing.assert_allclose(r.values("m.integral"), closed_form(t), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(r.values("m.Float64_discrete_input"), np.where(t < 0.55, 0.0, np.where(
        t < 1.2 - 1e-9, 2.0, -1.0)))
    # a signal's jump is set at the jump (a solver stop): the one at 0.55 shows from the row at 0.6, the one on
    # the communication point 0.3 in its own row; an event is set in the step it starts (1.2 -> 1.3, 1.5 -> 1.6)
    np.testing.assert_array_equal(r.values("m.Float64_discrete_output"), np.where(t < 0.55, 0.0, np.where(
        t < 1.25, 2.0, -1.0)))
    np.testing.assert_array_equal(r.values("m.Int32_output"), np.where(t < 0.3 - 1e-9, 0, 7))
    np.testing.assert_array_equal(r.values("m.Boolean_output"), np.where(t < 1.55, 0, 1))


def test_the_same_inputs_in_fmpy(types):
    import fmpy
    version, fmu = types
    # fmpy takes the discrete input as a table whose repeated times are events; the event at 1.2 is in the table
    table = np.array([(0.0, 0.0), (0.55, 0.0), (0.55, 2.0), (1.2, 2.0), (1.2, -1.0), (2.0, -1.0)],
                     dtype=[("time", float), ("Float64_discrete_input", float)])
    ref = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=2.0, output_interval=0.1, input=table,
                            start_values={"Float64_continuous_input": 1.0}, output=["integral"])
    data = scenario(fmu)
    data["inputs"][2:] = []
    data["events"] = data["events"][:1]
    r = cosim.run(data)
    ours = dict(zip(np.round(r.time, 9), r.values("m.integral")))
    theirs = {round(t, 9): x for t, x in zip(ref["time"], ref["integral"])}   # the last row per time
    common = sorted(set(ours) & set(theirs))
    assert len(common) == 21
    gap = max(abs(ours[t] - theirs[t]) for t in common)
    assert gap < 1e-9   # measured: 8.9e-16 (FMI 2 and FMI 3)
    np.testing.assert_allclose([theirs[t] for t in common], closed_form(np.array(common)), atol=1e-9)


def test_the_fixture_refuses_a_discrete_input_in_continuous_time(types):
    """The check the master passes above is real: the fixture's set in continuous-time mode fails."""
    from cosim.instance import FmiFailure, Instance
    from cosim.master import start
    from cosim.model_exchange import Partition
    version, fmu = types
    plan = cosim.validate(cosim.from_dict(scenario(fmu)))
    inst = Instance(plan.components["m"])
    try:
        layout, _, _ = start(plan, [inst])
        partition = Partition(plan, [inst], layout)
        partition.start(0.0)   # now in continuous-time mode
        with pytest.raises(FmiFailure):
            inst.check("set", layout.setters["m"](0.0), 0.0)   # every input, the discrete ones too
        assert "Float64_discrete_input can only be set after instantiation, in initialization mode or event mode" \
            in " ".join(inst.errors())
    finally:
        inst.close()


def test_a_discrete_input_outside_its_range_stops_the_run_in_model_exchange(types):
    version, fmu = types
    target = "Int32_input" if version == 2 else "UInt8_input"
    data = {"components": {"m": {"fmu": str(fmu), "interface": "model_exchange"}},
            "inputs": [{"to": f"m.{target}", "type": "step", "height": -1.0 if version == 3 else 2.0 ** 31,
                        "start_time": 0.5}],
            "run": {"stop": 1.0, "step": 0.1}}
    r = cosim.run(data)
    assert r.status == "failed"
    assert "is outside the range of " + ("Int32" if version == 2 else "UInt8") in r.error

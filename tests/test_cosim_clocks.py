"""FMI 3 clocks: the clocked ECU fixture (tests/fixtures/cosim_fixture_clocked.c) run in Scheduled Execution, as
clocked Co-Simulation (event mode) and as clocked Model Exchange, against the closed form of its ticks: a 1 ms
current loop, a 2 ms assist task (fixed: the scenario may set it), a supervisor whose 10 ms the FMU gives after
initialization, an output clock `alarm` every third supervisor tick that ticks the triggered input clock `ack`,
and a countdown clock `watchdog` 3 ms after each alarm. fmpy runs none of it: it cannot instantiate Scheduled
Execution, and in Co-Simulation and Model Exchange it never ticks an input clock (checked below)."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import clocked_fixture, run_cli, types_fixture, write_scenario  # noqa: E402

import cosim  # noqa: E402
from cosim.kernel import path  # noqa: E402

INTERFACES = ["scheduled_execution", "co_simulation", "model_exchange"]


@pytest.fixture(scope="module")
def ecu():
    fmu = clocked_fixture()
    if fmu is None:
        pytest.skip("no C compiler for the fixture")
    return fmu


def scenario(ecu, interface, **ecu_entry):
    return {"components": {"ecu": dict({"fmu": str(ecu), "interface": interface}, **ecu_entry)},
            "connections": [{"from": "ecu.alarm", "to": "ecu.ack"}],     # an output clock ticks an input clock
            "inputs": [{"to": "ecu.torque", "type": "ramp", "height": 1.0, "duration": 0.05}],
            "run": {"stop": 0.1, "step": 0.001}}


def closed_form(t, assist=0.002, h=0.001, shift=0.0):
    """The fixture's outputs at the communication points t (after the ticks there): tick counts and the
    partitions' values, computed tick by tick from their definitions."""
    n = np.rint(t / h).astype(int)
    fast = n + 1
    a, s = round(assist / h), round(shift / h)
    assist_ticks = np.where(n >= s, (n - s) // a + 1, 0)
    supervisor = n // 10 + 1
    alarms = supervisor // 3
    alarm_ticks = [10 * (3 * k - 1) for k in range(1, 100)]          # ticks of the 3rd, 6th, ... supervisor tick
    watchdog = np.array([sum(1 for a in alarm_ticks if a + 3 <= k) for k in n])
    current, command, c, cmd = [], [], 0.0, 0.0
    for k in range(n[-1] + 1):
        torque = min(k * h / 0.05, 1.0)                               # the ramp, sampled at the tick
        c = c + 0.5 * (torque - c)
        if k >= s and (k - s) % a == 0:
            cmd = 2.0 * c
        current.append(c)
        command.append(cmd)
    return {"fast_ticks": fast, "assist_ticks": assist_ticks, "supervisor_ticks": supervisor, "alarms": alarms,
            "acks": alarms, "alarm": alarms, "watchdog_ticks": watchdog, "current": np.array(current)[n],
            "command": np.array(command)[n]}


@pytest.mark.parametrize("interface", INTERFACES)
def test_every_partition_ticks_as_its_closed_form(ecu, interface):
    plan = cosim.validate(cosim.from_dict(scenario(ecu, interface)))
    if interface != "model_exchange":   # (Model Exchange runs in Python anyway: the partition)
        assert path(plan) == ("python", "FMI 3 clocks are ticked by the Python loop (ecu; cosim.clocks)")
    r = cosim.run(scenario(ecu, interface))
    assert r.status == "ok", r.error
    expected = closed_form(r.time)
    for name, values in expected.items():
        np.testing.assert_array_equal(r.values(f"ecu.{name}"), values, err_msg=name)
    if interface != "scheduled_execution":   # the continuous part: energy' = command, held between assist ticks
        energy = np.concatenate([[0.0], np.cumsum(expected["command"][:-1] * 0.001)])
        np.testing.assert_allclose(r.values("ecu.energy"), energy, rtol=1e-9, atol=1e-12)


def test_the_three_interfaces_give_the_same_ticks_and_values(ecu):
    runs = {i: cosim.run(scenario(ecu, i)) for i in INTERFACES}
    first = runs["scheduled_execution"]
    for interface, r in runs.items():
        for name in first.columns:
            if name != "ecu.energy":
                assert np.array_equal(r.values(name), first.values(name)), (interface, name)


@pytest.mark.parametrize("interface", INTERFACES)
def test_the_scenario_sets_a_fixed_clock(ecu, interface):
    r = cosim.run(scenario(ecu, interface, clocks={"assist": {"interval": 0.004, "shift": 0.003}}))
    assert r.status == "ok", r.error
    expected = closed_form(r.time, assist=0.004, shift=0.003)
    assert list(r.values("ecu.assist_ticks")[:8]) == [0, 0, 0, 1, 1, 1, 1, 2]   # at 3, 7, 11 ms, ...
    np.testing.assert_array_equal(r.values("ecu.assist_ticks"), expected["assist_ticks"])
    np.testing.assert_array_equal(r.values("ecu.command"), expected["command"])


def test_a_clocked_ecu_partition_in_a_closed_loop(ecu):
    """The ECU in Scheduled Execution samples a plant every 1 ms and commands it every 2 ms; the plant (the
    every-type fixture: x' = Float64_continuous_input + Float64_discrete_input) integrates the held command. The
    same loop as a recurrence, tick by tick."""
    plant = types_fixture(3)
    for interface in INTERFACES:
        data = {"components": {"ecu": {"fmu": str(ecu), "interface": interface, "parameters": {"assist_gain": -2.0}},
                               "plant": {"fmu": str(plant)}},
                "connections": [{"from": "plant.integral", "to": "ecu.torque", "transformation": {"factor": 1.0}},
                                {"from": "ecu.command", "to": "plant.Float64_continuous_input",
                                 "transformation": {"factor": 1.0}}],
                "inputs": [{"to": "plant.Float64_discrete_input", "type": "constant", "value": 1.0}],
                "run": {"stop": 0.1, "step": 0.001, "outputs": ["plant.integral", "ecu.command"]}}
        r = cosim.run(data)
        assert r.status == "ok", (interface, r.error)
        x, c, cmd, xs = 0.0, 0.0, 0.0, []
        for k in range(101):
            xs.append(x)
            c = c + 0.5 * (x - c)            # the fast partition samples the plant at t_k
            if k % 2 == 0:
                cmd = -2.0 * c               # the assist partition
            x = x + 0.001 * (cmd + 1.0)      # the plant's step with the command held
        np.testing.assert_allclose(r.values("plant.integral"), xs, rtol=0, atol=1e-14, err_msg=interface)


def test_clock_checks_name_the_key(ecu):
    def error(data):
        with pytest.raises(cosim.ScenarioError) as e:
            cosim.validate(cosim.from_dict(data))
        return str(e.value)
    assert error(scenario(ecu, "co_simulation", clocks={"assist": {"interval": 0.0015}})) == (
        "components.ecu.clocks.assist: the clock's interval is 0.0015 s, not a whole number of run.step (0.001 s): "
        "clocks tick on communication points")
    assert error(scenario(ecu, "co_simulation", clocks={"fast": {"interval": 0.002}})) == (
        "components.ecu.clocks.fast: only the interval of a fixed input clock can be set; 'fast' is an input clock "
        "with intervalVariability constant")
    data = scenario(ecu, "co_simulation")
    data["connections"] = [{"from": "ecu.alarm", "to": "ecu.watchdog"}]
    assert error(data) == ("connections[0].to: 'ecu.watchdog' has intervalVariability countdown: only a triggered "
                           "input clock ticks when another clock does")
    data = dict(scenario(ecu, "scheduled_execution"), events=[{"time": 0.01, "set": "ecu.ack", "value": True}])
    assert error(data).startswith("events[0].set: 'ecu.ack' is a clock: clocks tick, they are not set")
    data = scenario(ecu, "co_simulation")
    data["run"]["stop"] = 0.1005
    assert error(data).startswith("run.stop: is not a whole number of run.step after run.start; clocks (ecu)")
    plant = types_fixture(3)
    assert error({"components": {"p": {"fmu": str(plant), "interface": "scheduled_execution"}}}) == (
        "components.p.fmu: CosimFixtureTypes3.fmu has no Scheduled Execution interface (interface: "
        "scheduled_execution)")


def test_a_clock_column_counts_its_ticks_in_results_csv(ecu, tmp_path):
    path_ = write_scenario(tmp_path, f"""
components:
  ecu:
    fmu: {ecu}
    interface: scheduled_execution
    clocks: {{assist: {{interval: 0.004}}}}
connections:
  - {{from: ecu.alarm, to: ecu.ack}}
inputs:
  - {{to: ecu.torque, type: constant, value: 1.0}}
run: {{output_interval: 0.01, outputs: [ecu.fast, ecu.alarm, ecu.fast_ticks, ecu.command]}}
""")
    done = run_cli("run", path_, "--out", tmp_path / "out", "--no-plots", "--quiet")
    assert done.returncode == 0, done.stderr
    lines = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert lines[0] == "time,ecu.fast,ecu.alarm,ecu.fast_ticks,ecu.command"
    assert lines[1] == "0.0,1,0,1,1.0"            # every clock ticks at 0: fast once, current 0.5, command 2 x 0.5
    assert lines[3].startswith("0.02,21,1,21,")     # the third supervisor tick: the first alarm
    done = run_cli("validate", path_)
    assert "stepping loop: python (FMI 3 clocks are ticked by the Python loop (ecu; cosim.clocks))" in done.stdout


def test_fmpy_never_ticks_these_clocks(ecu):
    """What fmpy 0.3.32 does with the same FMU (the evidence for the module docstring)."""
    import fmpy
    for fmi_type, options in (("CoSimulation", {"use_event_mode": True}), ("ModelExchange", {})):
        r = fmpy.simulate_fmu(str(ecu), fmi_type=fmi_type, **options)
        assert r["fast_ticks"][-1] == 0 and r["supervisor_ticks"][-1] == 0   # no partition ever ran
    with pytest.raises(Exception, match="fmi_type must be one of"):
        fmpy.simulate_fmu(str(ecu), fmi_type="ScheduledExecution")


def test_the_clocked_ecu_partition_drives_the_steering_column(ecu, fmu_dir, tmp_path):
    """The scenario of docs/cosim.md ("Clocks"): the native FMI 3 steering column with the clocked ECU as its
    assist controller. Each interface runs it the same; the ECU's command is its partitions' recurrence over the
    torsion torque it sampled."""
    text = f"""
components:
  column: {{block: SteeringColumn, fmi_version: 3}}
  ecu:
    fmu: {ecu}
    interface: INTERFACE
    clocks: {{assist: {{interval: 0.002}}}}
    parameters: {{assist_gain: 0.5}}
connections:
  - {{from: column.tau_torsion, to: ecu.torque}}
  - {{from: ecu.command, to: column.tau_motor, transformation: {{factor: 1.0}}}}
  - {{from: ecu.alarm, to: ecu.ack}}
inputs:
  - {{to: column.tau_driver, type: driver_profile, amplitude: 1.0, t_release: 1.0}}
run: {{stop: 2.0, step: 0.001, outputs: [column.omega_sw, ecu.torque, ecu.command, ecu.alarm]}}
"""
    runs = {}
    for interface in INTERFACES:
        path_ = Path(tmp_path) / f"{interface}.yaml"
        path_.write_text(text.replace("INTERFACE", interface))
        r = runs[interface] = cosim.run(path_)
        assert r.status == "ok", (interface, r.error)
    first = runs["scheduled_execution"]
    for r in runs.values():
        assert all(np.array_equal(r.values(c), first.values(c)) for c in first.columns)
    c, cmd, expected = 0.0, 0.0, []
    for k, torque in enumerate(first.values("ecu.torque")):   # the torsion torque each fast tick sampled
        c = c + 0.5 * (torque - c)
        if k % 2 == 0:
            cmd = 0.5 * c
        expected.append(cmd)
    assert np.array_equal(first.values("ecu.command"), expected)
    assert first.values("ecu.alarm")[-1] == 67 and np.max(np.abs(first.values("column.omega_sw"))) > 0.1

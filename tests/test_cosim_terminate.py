"""An FMU that ends the simulation ends the run normally (status terminated, exit 0), with the row at the time
it ended: FMI 2 (fmi2Discard with fmi2Terminated) and FMI 3 (terminateSimulation), Co-Simulation in the kernel
and the Python loop, and Model Exchange. The fixture (tests/fixtures/cosim_fixture_stair.c) counts whole seconds
from 1 and ends the simulation when its count steps at t = 9; it is compared with fmpy.simulate_fmu."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import run_cli, stair_fixture, write_scenario  # noqa: E402

import cosim  # noqa: E402
from cosim.kernel import library, path  # noqa: E402


@pytest.fixture(scope="module", params=[2, 3])
def stair(request):
    fmu = stair_fixture(request.param)
    if fmu is None:
        pytest.skip("no C compiler for the fixture")
    return request.param, fmu


@pytest.mark.parametrize("kernel", [True, False])
def test_co_simulation_ends_at_9_with_its_row_as_fmpy(stair, kernel):
    import fmpy
    version, fmu = stair
    # stop 10, step 0.2: the FMU's DefaultExperiment; the kernel exchanges Float64 only: level = counter
    data = {"components": {"m": {"fmu": str(fmu)}}, "run": {"kernel": kernel, "outputs": ["m.level"]}}
    if kernel and library() is None:
        pytest.skip("kernel not built")
    assert path(cosim.validate(cosim.from_dict(data)))[0] == ("kernel" if kernel else "python")
    r = cosim.run(data)
    assert r.status == "terminated"
    assert r.error == "m: the FMU asked to terminate at t = 9"
    assert r.simulated_time == 9.0 and r.steps == 45
    ref = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation")
    np.testing.assert_allclose(r.time, ref["time"], rtol=0, atol=1e-12)   # the same 46 rows, 0 .. 9
    assert r.time[-1] == 9.0
    assert np.array_equal(r.values("m.level"), ref["level"])
    assert r.values("m.level")[-1] == 10.0


def test_model_exchange_ends_at_9_with_its_row(stair):
    import fmpy
    version, fmu = stair
    r = cosim.run({"components": {"m": {"fmu": str(fmu), "interface": "model_exchange"}}})
    assert r.status == "terminated"
    assert r.error == "m: the FMU asked to terminate at t = 9"
    assert r.time[-1] == 9.0 and len(r.time) == 46
    ref = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", output_interval=0.2)
    # fmpy samples each event time before and after the event; the last row per time is after it. At t = 9 the
    # event ends the simulation and fmpy keeps only the row before it (counter 9); ours is after it (10).
    last = {round(t, 9): c for t, c in zip(ref["time"], ref["counter"])}
    ours = dict(zip(np.round(r.time, 9), r.values("m.counter")))
    assert all(ours[t] == last[t] for t in ours if t < 9)
    assert ours[9.0] == 10 and last[9.0] == 9


def test_the_end_between_recorded_rows_gets_its_own_row(stair):
    version, fmu = stair
    r = cosim.run({"components": {"m": {"fmu": str(fmu), "parameters": {"stop_at": 8.5, "period": 0.5}}},
                   "run": {"step": 0.25, "output_interval": 1.0}})
    assert r.status == "terminated" and r.error == "m: the FMU asked to terminate at t = 8.5"
    assert list(r.time[-3:]) == [7.0, 8.0, 8.5]
    assert list(r.values("m.counter")[-3:]) == [15, 17, 18]   # 1 + 2 t, and the step at 8.5


def test_cli_exits_0_with_a_note_and_the_row_in_results_csv(stair, tmp_path):
    version, fmu = stair
    path_ = write_scenario(tmp_path, f"components:\n  m: {{fmu: {fmu}}}\n")
    done = run_cli("run", path_, "--out", tmp_path / "out", "--no-plots", "--quiet")
    assert done.returncode == 0, done.stderr
    assert "note: m: the FMU asked to terminate at t = 9" in done.stderr
    lines = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert lines[0] == "time,m.counter,m.level" and lines[-1] == "9.0,10,10.0"

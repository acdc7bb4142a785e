"""SSP 1.0: export-ssp runs in libcosim, fmpy.ssp and Ecos like `cosim run` with jacobi; `cosim run x.ssp` imports.

Every comparison is to 1e-6 of each column's largest magnitude, over a shortened run (4 s, release at 2 s).
torque_estimation runs at 0.5 ms: with jacobi at 1 ms its observer loop diverges (docs/cosim.md).
"""
import math
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
sys.path.insert(0, str(Path(__file__).parent))
from cosim_testkit import fixture_fmus, run_cli  # noqa: E402
from interop_tools import SSP_STEP as STEP, SSP_STOP as STOP, ecos_ssp, ecos_simulation, fmpy_ssp  # noqa: E402
from interop_tools import libcosim_ssp as _libcosim, libcosim_ssp_load_code, ssp_overrides as _overrides  # noqa: E402

import cosim  # noqa: E402
from cosim.plan import build_plan  # noqa: E402
from cosim.scenario import load_scenario  # noqa: E402
from cosim.apps.ssp_export import export_ssp  # noqa: E402
from cosim.apps.ssp_import import load_ssp  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "cosim" / "scenarios"
TOL = 1e-6


@pytest.fixture(scope="module")
def exported(fmu_dir, tmp_path_factory):
    """{scenario: (our jacobi Result, .ssp path, export log)}."""
    out = {}
    for name in STEP:
        scenario = load_scenario(SCENARIOS / f"{name}.yaml", _overrides(name))
        ours = cosim.run(scenario)
        assert ours.ok, ours.error
        path = tmp_path_factory.mktemp("ssp") / f"{name}.ssp"
        out[name] = ours, path, export_ssp(build_plan(scenario), path)
    return out


def _assert_columns_match(ours, theirs, columns, rows=slice(1, None)):
    """theirs[k, j] against our row k + 1 (theirs holds the values after each step)."""
    for j, column in enumerate(columns):
        a = ours.values(column)[rows]
        scale = np.abs(a).max()
        assert scale > 0, column
        err = np.abs(theirs[:, j] - a).max()
        assert err <= TOL * scale, f"{column}: {err:.3g} > {TOL:g} x {scale:.3g}"


def test_archive_holds_ssd_parameter_sets_fmus_and_signal_source(exported):
    from fmpy.ssp.ssd import read_ssd
    _, path, log = exported["torque_estimation"]
    names = set(zipfile.ZipFile(path).namelist())
    assert {"SystemStructure.ssd", "resources/ecu.ssv", "resources/tire.ssv", "resources/SteeringColumn.fmu",
            "resources/LuGreTire.fmu", "resources/EpsEcu.fmu", "resources/signals.fmu",
            "resources/export.log"} <= names
    ssd = read_ssd(str(path), validate=True)        # fmpy's SSP 1.0 schema check
    assert {e.name for e in ssd.system.elements} == {"column", "tire", "ecu", "signals"}
    assert len(ssd.system.connections) == 7          # six couplings + the driver torque from the source
    # the design hook's gains are in the ECU's parameter set
    ecu = zipfile.ZipFile(path).read("resources/ecu.ssv").decode()
    plan = build_plan(load_scenario(SCENARIOS / "torque_estimation.yaml"))
    k1 = plan.components["ecu"].parameters["K[1]"]
    assert f'<ssv:Parameter name="K[1]">\n      <ssv:Real value="{k1!r}"' in ecu
    assert any("tire.v: constant signal 2.77778" in line for line in log)


def test_fmpy_validates_the_signal_source_fmu(exported, tmp_path):
    from fmpy.validation import validate_fmu
    _, path, _ = exported["closed_loop_lqr"]
    zipfile.ZipFile(path).extract("resources/signals.fmu", tmp_path)
    assert validate_fmu(str(tmp_path / "resources" / "signals.fmu")) == []


# --- libcosim -------------------------------------------------------------------------------------------------

def test_libcosim_runs_exported_torque_estimation_like_cosim_jacobi(exported):
    pytest.importorskip("libcosimpy")
    ours, path, _ = exported["torque_estimation"]
    outputs = [c for c in ours.columns if c != "column.tau_driver"]
    theirs = _libcosim(path, STEP["torque_estimation"], ours.steps, outputs + ["column.tau_driver"])
    _assert_columns_match(ours, theirs[:, :-1], outputs)
    # an input read back in libcosim is the value the FMU was given for the step just taken: our row before
    _assert_columns_match(ours, theirs[:, -1:], ["column.tau_driver"], rows=slice(0, -1))


def test_libcosim_cannot_load_closed_loop_lqr_its_ecu_mode_is_an_enumeration(exported):
    """libcosim's SSP parser aborts the process on an ssv:Enumeration value (ecu.mode = state_feedback),
    and libcosim ignores FMI 2 Enumeration variables, so this mode cannot be set there."""
    pytest.importorskip("libcosimpy")
    _, path, _ = exported["closed_loop_lqr"]
    assert '<ssv:Enumeration value="state_feedback"' in zipfile.ZipFile(path).read("resources/ecu.ssv").decode()
    r = subprocess.run([sys.executable, "-c", libcosim_ssp_load_code(path)], capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "loaded" not in r.stdout
    assert "ssp_parser" in r.stderr


# --- fmpy.ssp -------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(STEP))
def test_fmpy_ssp_runs_the_export_like_cosim_jacobi(exported, name):
    """fmpy.ssp's limits: it records connectors only (every recorded output is a connector in our SSD), it
    ignores LinearTransformation (these scenarios need none) and starts every connector at 0 (so do these)."""
    ours, path, _ = exported[name]
    theirs = fmpy_ssp(path, STEP[name], ours.columns)
    assert len(theirs) == ours.steps
    _assert_columns_match(ours, theirs, ours.columns)


# --- Ecos -----------------------------------------------------------------------------------------------------

def _ecos():
    try:
        return ecos_simulation()
    except (ImportError, OSError) as e:     # OSError: libtbb missing (.ci/run installs it)
        pytest.skip(f"ecospy unavailable: {e}")


def test_ecos_runs_exported_torque_estimation(exported):
    """Ecos applies a parameter set only when init() names it (ours are named after the scenario). The column
    and ECU match to 1e-6. After a step Ecos has already passed the next step's inputs on, and the tire's
    outputs depend directly on its inputs (delta, delta_dot): read then, they differ from ours (taken with
    the inputs of the step just done) by up to 1e-5 of their maximum, so the tolerance there is 2e-5. The
    coupling itself is the same: the column the tire drives matches to 1e-11."""
    _ecos()
    ours, path, _ = exported["torque_estimation"]
    theirs = ecos_ssp(path, STEP["torque_estimation"], ours.steps, ours.columns, "torque_estimation")
    exact = [j for j, c in enumerate(ours.columns) if not c.startswith("tire.")]
    _assert_columns_match(ours, theirs[:, exact], [ours.columns[j] for j in exact])
    for j, column in enumerate(ours.columns):
        if column.startswith("tire."):
            a = ours.values(column)[1:]
            assert np.abs(theirs[:, j] - a).max() <= 2e-5 * np.abs(a).max(), column


def test_ecos_refuses_closed_loop_lqr_its_ecu_mode_is_an_enumeration(exported):
    """Ecos reads no ssv:Enumeration, so the ECU mode state_feedback cannot be set there."""
    EcosSimulation = _ecos()
    _, path, _ = exported["closed_loop_lqr"]
    with pytest.raises(Exception, match="Unknown XML node in ssv:Parameter"):
        EcosSimulation(ssp_path=str(path), step_size=STEP["closed_loop_lqr"])


# --- import ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(STEP))
def test_cosim_run_of_the_export_matches_the_scenario(exported, name, tmp_path):
    ours, path, _ = exported[name]
    scenario = load_ssp(path, {"run.input_derivatives": 0})  # as ours: the signal source gives no slopes
    assert scenario.ssp_warnings == []
    assert scenario.data["run"]["step"] == STEP[name]     # from the signal source's DefaultExperiment
    theirs = cosim.run(scenario)
    assert theirs.ok, theirs.error
    assert theirs.steps == ours.steps
    _assert_columns_match(ours, np.column_stack([theirs.values(c)[1:] for c in ours.columns]), ours.columns)
    r = run_cli("run", path, "--out", tmp_path / "out", "--no-plots", "--quiet", "--set", "run.input_derivatives=0",
                cwd=ROOT)   # jacobi at 0.5 ms: the observer loop diverges with input derivatives (docs/cosim.md)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "results.csv").is_file()


def test_a_unit_conversion_is_exported_as_linear_transformation(tmp_path):
    fmus = fixture_fmus()
    data = {
        "components": {"col": {"fmu": str(fmus["lag_rad"]), "parameters": {"a": 0.5, "x0": 0.3}},
                       "tire": {"fmu": str(fmus["tire_deg"]),
                                "ports": {"delta": "steer_deg", "delta_dot": "steer_rate", "tau": "torque"}}},
        "connections": [{"from": "col.y", "to": "tire.delta"}, {"from": "tire.tau", "to": "col.u"}],
        "inputs": [{"to": "tire.delta_dot", "type": "constant", "value": 0.0}],
        "run": {"stop": 1.0, "step": 0.01, "algorithm": "jacobi"},
    }
    ours = cosim.run(data)
    assert ours.ok, ours.error
    log = export_ssp(build_plan(cosim.from_dict(data)), tmp_path / "deg.ssp")
    ssd = zipfile.ZipFile(tmp_path / "deg.ssp").read("SystemStructure.ssd").decode()
    assert f'<ssc:LinearTransformation factor="{180 / math.pi!r}" offset="0.0"' in ssd
    assert any("LinearTransformation factor 57.2957795131" in line for line in log)
    theirs = cosim.run(load_ssp(tmp_path / "deg.ssp", {"run.step": 0.01}))
    assert theirs.ok, theirs.error
    for column in ("col.y", "tire.tau"):    # the import names FMU variables: 'torque' is the tire's 'tau'
        name = column if column != "tire.tau" else "tire.torque"
        np.testing.assert_allclose(theirs.values(name), ours.values(column), rtol=1e-12, atol=1e-14)


def test_events_go_into_the_signal_table_or_are_listed_as_not_exported(fmu_dir, tmp_path):
    """An input event on a sampled signal is part of the table; a parameter event is not exported and
    printed as a warning, so the runs agree until it."""
    events = ["events=[{time: 0.5, set: column.tau_driver, value: 0.25}, {time: 1.5, set: ecu.mode, value: off}]",
              "run.stop=2.0", "run.algorithm=jacobi", "run.input_derivatives=0"]
    path = tmp_path / "events.ssp"
    r = run_cli("export-ssp", SCENARIOS / "closed_loop_lqr.yaml", "--out", path, *[x for e in events for x in ("--set", e)])
    assert r.returncode == 0, r.stderr
    assert "events[0]: column.tau_driver = 0.25 from t = 0.5 s is part of the signal source's table" in r.stdout
    assert r.stderr == ("warning: NOT EXPORTED events[1]: setting ecu.mode = off at t = 1.5 s (SSP 1.0 has no "
                        "timed events; the tool keeps the initial value)\n")
    ours = cosim.run(SCENARIOS / "closed_loop_lqr.yaml", overrides=events)
    theirs = cosim.run(load_ssp(path, {"run.input_derivatives": 0}))  # the signal source gives no slopes
    assert ours.ok and theirs.ok
    before = ours.time < 1.5
    for column in ours.columns:
        np.testing.assert_allclose(theirs.values(column)[before], ours.values(column)[before], rtol=0,
                                   atol=1e-12 * np.abs(ours.values(column)).max())
    assert ours.values("column.tau_driver")[ours.time >= 0.5].max() == 0.25


STANDARD_SSD = """\
<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    version="1.0" name="wheel_and_tire" generationTool="hand-written">
  <ssd:System name="wheel_and_tire">
    <ssd:Connectors>
      <ssd:Connector name="speed" kind="output"><ssc:Real unit="rad/s"/></ssd:Connector>
    </ssd:Connectors>
    <ssd:Elements>
      <ssd:Component name="wheel" type="application/x-fmu-sharedlibrary" source="resources/SteeringColumn.fmu">
        <ssd:Connectors>
          <ssd:Connector name="tau_load" kind="input"><ssc:Real unit="N.m"/></ssd:Connector>
          <ssd:Connector name="delta" kind="output"><ssc:Real unit="rad"/></ssd:Connector>
          <ssd:Connector name="delta_dot" kind="output"><ssc:Real unit="rad/s"/></ssd:Connector>
          <ssd:Connector name="omega_sw" kind="output"><ssc:Real unit="rad/s"/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ElementGeometry x1="0" y1="0" x2="10" y2="10"/>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding prefix="wheel.">
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="initial">
                <ssv:Parameters>
                  <ssv:Parameter name="wheel.theta_sw_0"><ssv:Real value="0.5"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="tire" type="application/x-fmu-sharedlibrary" source="resources/LuGreTire.fmu">
        <ssd:Connectors>
          <ssd:Connector name="delta" kind="input"><ssc:Real unit="rad"/></ssd:Connector>
          <ssd:Connector name="delta_dot" kind="input"><ssc:Real unit="rad/s"/></ssd:Connector>
          <ssd:Connector name="tau_load" kind="output"><ssc:Real unit="N.m"/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="resources/tire.ssv"/>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="wheel" startConnector="delta" endElement="tire" endConnector="delta">
        <ssc:LinearTransformation factor="0.5" offset="0.01"/>
      </ssd:Connection>
      <ssd:Connection startElement="wheel" startConnector="delta_dot" endElement="tire" endConnector="delta_dot">
        <ssc:LinearTransformation factor="0.5"/>
      </ssd:Connection>
      <ssd:Connection startElement="tire" startConnector="tau_load" endElement="wheel" endConnector="tau_load"/>
      <ssd:Connection startElement="wheel" startConnector="omega_sw" endConnector="speed"/>
    </ssd:Connections>
    <ssd:Annotations>
      <ssc:Annotation type="org.example.layout"/>
    </ssd:Annotations>
  </ssd:System>
  <ssd:Units>
    <ssc:Unit name="rad"><ssc:BaseUnit rad="1"/></ssc:Unit>
  </ssd:Units>
  <ssd:DefaultExperiment startTime="0.0" stopTime="1.0"/>
</ssd:SystemStructureDescription>
"""
TIRE_SSV = """\
<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="tire">
  <ssv:Parameters>
    <ssv:Parameter name="v"><ssv:Real value="2.0"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


def test_import_of_a_hand_written_ssd_warns_by_name_and_matches_libcosim(fmu_dir, tmp_path):
    """An SSD in the style of the standard's examples: inline parameter set with a prefix, a referenced .ssv,
    LinearTransformations, plus a system connector, geometry and an annotation, which are reported."""
    from fmpy.ssp.ssd import validate_tree
    from lxml import etree
    validate_tree(etree.fromstring(STANDARD_SSD.encode()), "SystemStructureDescription.xsd")
    path = tmp_path / "wheel_and_tire.ssp"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", STANDARD_SSD)
        zf.writestr("resources/tire.ssv", TIRE_SSV)
        for block in ("SteeringColumn", "LuGreTire"):
            zf.write(fmu_dir / "native" / "fmi2" / f"{block}.fmu", f"resources/{block}.fmu")
    scenario = load_ssp(path)
    assert scenario.ssp_warnings == [
        "System 'wheel_and_tire': ssd:Connectors is not supported by the importer and was ignored",
        "System 'wheel_and_tire': ssd:Annotations is not supported by the importer and was ignored",
        "Component 'wheel': ssd:ElementGeometry is not supported by the importer and was ignored",
        "Connection wheel.omega_sw -> None.speed: connections to the system's own connectors are not supported; "
        "ignored"]
    assert scenario.data["components"]["wheel"]["parameters"] == {"theta_sw_0": 0.5}
    assert scenario.data["components"]["tire"]["start"] == {"v": 2.0}
    scenario.data["run"]["input_derivatives"] = 0   # libcosim holds the inputs
    ours = cosim.run(scenario, overrides=None)
    assert ours.ok, ours.error
    r = run_cli("run", path, "--out", tmp_path / "out", "--no-plots", "--quiet", cwd=ROOT)
    assert r.returncode == 0 and "warning: Component 'wheel': ssd:ElementGeometry" in r.stderr
    pytest.importorskip("libcosimpy")
    # libcosim requires startElement and endElement on every connection and ignores a binding's prefix: it
    # gets the SSD without the connection to the system's own connector and with the prefix removed
    edits = [('      <ssd:Connection startElement="wheel" startConnector="omega_sw" endConnector="speed"/>\n', ""),
             ('<ssd:ParameterBinding prefix="wheel.">', "<ssd:ParameterBinding>"),
             ('name="wheel.theta_sw_0"', 'name="theta_sw_0"')]
    ssd = STANDARD_SSD
    for old, new in edits:
        assert old in ssd
        ssd = ssd.replace(old, new)
    other = tmp_path / "for_libcosim.ssp"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(other, "w") as dst:
        for item in src.namelist():
            dst.writestr(item, ssd if item.endswith(".ssd") else src.read(item))
    h = scenario.data["run"]["step"]
    columns = ["wheel.omega_sw", "tire.tau_load", "tire.delta"]
    theirs = _libcosim(other, h, ours.steps, columns)
    _assert_columns_match(ours, theirs[:, :2], columns[:2])
    # the transformed input: libcosim reports the value given for the step just taken
    _assert_columns_match(ours, theirs[:, 2:], columns[2:], rows=slice(0, -1))
    delta = ours.values("tire.delta")
    np.testing.assert_allclose(delta, 0.5 * ours.values("wheel.delta") + 0.01, rtol=1e-12)


def test_bad_ssp_is_a_user_error(tmp_path):
    path = tmp_path / "broken.ssp"
    path.write_text("not a zip")
    r = run_cli("run", path)
    assert (r.returncode, r.stderr) == (2, "error: broken.ssp is not an SSP archive (not a zip file)\n")
    r = run_cli("export-ssp", SCENARIOS / "closed_loop_lqr.yaml", "--out", tmp_path / "x.zip")
    assert (r.returncode, r.stderr) == (2, f"error: --out: expected a file name ending in .ssp, got "
                                           f"'{tmp_path / 'x.zip'}'\n")

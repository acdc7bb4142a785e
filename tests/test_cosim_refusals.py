"""What the master cannot do with an FMU, `validate` refuses in one line, naming the key (docs/conformance.md)."""
import sys
import zipfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import clocked_fixture, run_cli, statespace_fixture, types_fixture  # noqa: E402

import cosim  # noqa: E402


def refusal(data):
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(data))
    text = str(e.value)
    assert "\n" not in text
    return text


def rezip(source, target, replace=None, drop=()):
    """A copy of an FMU with modelDescription.xml edited (replace: {old: new}) and entries dropped."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for name in zin.namelist():
            if any(name.startswith(d) for d in drop):
                continue
            data = zin.read(name)
            if name == "modelDescription.xml":
                text = data.decode()
                for old, new in (replace or {}).items():
                    assert old in text
                    text = text.replace(old, new)
                data = text.encode()
            zout.writestr(name, data)
    return target


def test_an_fmi_1_fmu(tmp_path):
    fmu = tmp_path / "old.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", '<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription '
                    'fmiVersion="1.0" modelName="old" modelIdentifier="old" guid="{0}" numberOfContinuousStates="0" '
                    'numberOfEventIndicators="0"><ModelVariables/></fmiModelDescription>')
    assert refusal({"components": {"o": {"fmu": str(fmu)}}, "run": {"stop": 1, "step": 0.1}}) == (
        "components.o.fmu: old.fmu is an FMI 1.0 FMU; the master runs FMI 2.0 and 3.0")


def test_an_fmu_without_a_binary_for_this_platform(tmp_path):
    fmu = rezip(types_fixture(3), tmp_path / "sources_only.fmu", drop=("binaries/",))
    with zipfile.ZipFile(fmu, "a") as zf:
        zf.writestr("sources/model.c", "/* ... */")
    text = refusal({"components": {"m": {"fmu": str(fmu)}}})
    assert text.startswith("components.m.fmu: sources_only.fmu has no binary for this platform "
                           "(binaries/x86_64-linux/cosim_fixture_types3.so): it ships sources only")


def test_an_fmu_that_can_be_instantiated_once(tmp_path):
    fmu = rezip(types_fixture(3), tmp_path / "once.fmu", replace={
        '<CoSimulation modelIdentifier="cosim_fixture_types3"':
            '<CoSimulation modelIdentifier="cosim_fixture_types3" canBeInstantiatedOnlyOncePerProcess="true"'})
    assert cosim.validate(cosim.from_dict({"components": {"a": {"fmu": str(fmu)}}}))
    assert refusal({"components": {"a": {"fmu": str(fmu)}, "b": {"fmu": str(fmu)}}}) == (
        "components.b: once.fmu declares canBeInstantiatedOnlyOncePerProcess, and components.a already instantiates it")


def test_events_on_structural_parameters_and_clocks():
    fmu = statespace_fixture()
    data = {"components": {"s": {"fmu": str(fmu)}}, "events": [{"time": 1.0, "set": "s.n", "value": 2}]}
    assert refusal(data) == ("events[0].set: cannot set 's.n' during the run: it is a structural parameter, set in "
                             "configuration mode before initialization (components.s.parameters)")


def test_export_ssp_refuses_what_ssp_1_cannot_say(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(f"components:\n  ecu: {{fmu: {clocked_fixture()}, interface: scheduled_execution}}\n")
    done = run_cli("export-ssp", path, "--out", tmp_path / "s.ssp")
    assert done.returncode == 2
    assert done.stderr.strip() == "error: export-ssp: SSP 1.0 has no clocks; components ecu are clocked"
    path.write_text(f"components:\n  s: {{fmu: {statespace_fixture()}}}\n")
    done = run_cli("export-ssp", path, "--out", tmp_path / "s.ssp")
    assert done.stderr.strip() == "error: export-ssp: SSP 1.0 connectors are scalars; 's.y[1]' is an element of an array"

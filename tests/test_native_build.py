"""Native C FMUs: validation, the port contract against the Python declarations, archive layout,
self-containment of the binaries, reproducible builds and rebuilding from the shipped sources."""
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

sys.path.insert(0, str(Path(__file__).parent / "native"))
import native_support as ns  # noqa: E402
from fmus.native import build_native  # noqa: E402

CASES = [(b, v) for b in ns.BLOCKS for v in ns.VERSIONS]
IDS = [f"{b}-fmi{v}" for b, v in CASES]


@pytest.mark.parametrize("block,version", CASES, ids=IDS)
def test_fmpy_validate_reports_no_problem(block, version):
    assert validate_fmu(str(ns.native_fmus()[block, version])) == []


@pytest.mark.parametrize("block,version", CASES, ids=IDS)
def test_every_float_variable_has_a_defined_unit(block, version):
    md = read_model_description(str(ns.native_fmus()[block, version]))
    defined = {u.name for u in md.unitDefinitions}
    floats = [v for v in md.modelVariables if v.type in ("Real", "Float64")]
    assert floats and all(v.unit in defined for v in floats), [v.name for v in floats if v.unit not in defined]
    if version == 3:
        assert next(v for v in md.modelVariables if v.causality == "independent").unit == "s"


@pytest.mark.parametrize("block,version", CASES, ids=IDS)
def test_port_contract_and_defaults_equal_the_python_declarations(block, version):
    """Names, value references, causality, variability, units, min and start values (including the ECU
    gains computed by models/) are those of the pythonfmu slave; native-only variables come after them."""
    md = read_model_description(str(ns.native_fmus()[block, version]))
    by_vr = {v.valueReference: v for v in md.modelVariables}
    declared = build_native.DECLARATIONS[block].variables
    for vr, var in enumerate(declared):
        v = by_vr[vr]
        assert (v.name, v.causality, v.variability) == (var.name, var.causality, var.variability)
        if var.enum:
            assert v.type == "Enumeration" and [i.name for i in v.declaredType.items] == list(var.enum)
            if var.causality != "output":
                assert int(v.start) == var.enum.index(var.start) + 1
            continue
        assert v.unit == var.unit, var.name
        if var.min is not None:
            assert float(v.min) == var.min
        if var.causality != "output":
            assert float(v.start) == var.start, var.name  # exact: repr round trip through C and XML
    extra = [v for v in md.modelVariables if v.valueReference >= len(declared)]
    assert all(v.causality in ("local", "independent") for v in extra)


def test_python_fmus_declare_the_same_ports(python_fmus):
    for block in ns.BLOCKS:
        py = read_model_description(str(python_fmus[block]))
        nat = read_model_description(str(ns.native_fmus()[block, 2]))
        nat_by_name = {v.name: v for v in nat.modelVariables}
        for v in py.modelVariables:
            n = nat_by_name[v.name]
            assert (n.valueReference, n.causality, n.variability, n.unit, n.start) == \
                (v.valueReference, v.causality, v.variability, v.unit, v.start), v.name


@pytest.mark.parametrize("block,version", CASES, ids=IDS)
def test_model_exchange_structure(block, version):
    md = read_model_description(str(ns.native_fmus()[block, version]))
    assert md.modelExchange is not None and md.coSimulation is not None
    assert md.numberOfEventIndicators == 0
    states = [d.variable.derivative for d in md.derivatives]
    expected = [s for s, _, _ in build_native.NATIVE[block].states]
    assert [s.name for s in states] == expected
    assert all(s.nominal is not None and float(s.nominal) > 0 for s in states)
    for iface in (md.modelExchange, md.coSimulation):
        assert iface.canGetAndSetFMUstate and iface.canSerializeFMUstate
        assert not iface.providesDirectionalDerivative


@pytest.mark.parametrize("block,version", CASES, ids=IDS)
def test_archive_carries_binary_and_every_listed_source(block, version):
    path = ns.native_fmus()[block, version]
    names = set(zipfile.ZipFile(path).namelist())
    plat = "linux64" if version == 2 else "x86_64-linux"
    assert f"binaries/{plat}/{block}.so" in names
    md = read_model_description(str(path))
    listed = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert listed and all(f"sources/{f}" in names for f in listed)
    assert f"sources/{block}_vars.h" in names
    if version == 3:
        assert "sources/buildDescription.xml" in names
    else:
        text = zipfile.ZipFile(path).read("modelDescription.xml").decode()
        assert text.count("<SourceFiles>") == 2  # in ModelExchange and CoSimulation
    assert not any(n.endswith((".o", ".pyc")) for n in names)


FMI2_FUNCTIONS = """GetTypesPlatform GetVersion SetDebugLogging Instantiate FreeInstance SetupExperiment
EnterInitializationMode ExitInitializationMode Terminate Reset GetReal GetInteger GetBoolean GetString SetReal
SetInteger SetBoolean SetString GetFMUstate SetFMUstate FreeFMUstate SerializedFMUstateSize SerializeFMUstate
DeSerializeFMUstate GetDirectionalDerivative EnterEventMode NewDiscreteStates EnterContinuousTimeMode
CompletedIntegratorStep SetTime SetContinuousStates GetDerivatives GetEventIndicators GetContinuousStates
GetNominalsOfContinuousStates SetRealInputDerivatives GetRealOutputDerivatives DoStep CancelStep GetStatus
GetRealStatus GetIntegerStatus GetBooleanStatus GetStringStatus""".split()


def _fmi3_functions():
    text = (build_native.fmi_include_dir() / "fmi3Functions.h").read_text()
    return sorted(set(re.findall(r"FMI3_Export fmi3(\w+)TYPE", text)))


@pytest.mark.parametrize("block,version", CASES, ids=IDS)
def test_binary_is_self_contained_and_exports_the_fmi_api(block, version):
    if not shutil.which("nm"):
        pytest.skip("nm (binutils) not installed")
    so = ns.binary_of(ns.native_fmus()[block, version])
    undefined = subprocess.run(["nm", "-D", "--undefined-only", str(so)], capture_output=True, text=True,
                               check=True).stdout
    names = [line.split()[-1].split("@")[0] for line in undefined.splitlines() if line.strip()]
    assert names and not [n for n in names if n.startswith(("Py", "_Py"))]
    allowed_libs = ("GLIBC",)  # libc and libm only
    assert all(any(lib in line for lib in allowed_libs) or line.split()[0] == "w"
               for line in undefined.splitlines() if line.strip()), undefined
    defined = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True,
                             check=True).stdout
    exported = {line.split()[-1] for line in defined.splitlines() if " T " in line}
    api = {f"fmi2{f}" for f in FMI2_FUNCTIONS} if version == 2 else {f"fmi3{f}" for f in _fmi3_functions()}
    assert len(api) > 40 and api <= exported, sorted(api - exported)
    assert exported <= api, f"internal symbols leak: {sorted(exported - api)}"  # FMI 3: no name prefix


def test_build_is_reproducible(tmp_path):
    a = build_native.build_fmu("LuGreTire", 3, tmp_path / "a")
    b = build_native.build_fmu("LuGreTire", 3, tmp_path / "b")
    assert a.read_bytes() == b.read_bytes() == ns.native_fmus()["LuGreTire", 3].read_bytes()


def test_header_is_generated_from_the_python_declarations():
    from fmus.declarations import ECU_DEFAULT as DEFAULT
    text = build_native.generate_header("EpsEcu", "{t}")
    assert f'"K[1]", EPS_REAL, EPS_PARAMETER, EPS_FIXED, EPS_RULE_ANY, 0, {float(DEFAULT.K[0])!r}' in text
    assert f'"Le[4,2]", EPS_REAL, EPS_PARAMETER, EPS_FIXED, EPS_RULE_ANY, 0, {float(DEFAULT.Le[3, 1])!r}' in text
    assert '"Jv", EPS_REAL, EPS_PARAMETER, EPS_FIXED, EPS_RULE_POSITIVE' in text
    assert '"Bm", EPS_REAL, EPS_PARAMETER, EPS_FIXED, EPS_RULE_NONNEGATIVE' in text


@pytest.mark.skipif(not shutil.which("cmake"), reason="cmake not installed")
@pytest.mark.parametrize("version", ns.VERSIONS)
def test_rebuild_from_the_shipped_sources_with_fmpy(tmp_path, version):
    """fmpy's own CMake build (fmpy.build.build_platform_binary) compiles sources/ into a working binary
    that reproduces the shipped binary's results bit for bit."""
    from fmpy.build import build_platform_binary
    src = ns.native_fmus()["LuGreTire", version]
    unzip = tmp_path / "fmu"
    zipfile.ZipFile(src).extractall(unzip)
    so = next((unzip / "binaries").rglob("LuGreTire.so"))
    so.unlink()
    (tmp_path / "build").mkdir()
    build_platform_binary(unzip, build_dir=tmp_path / "build")
    assert so.exists()
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(rebuilt, "w") as zf:
        for f in sorted(unzip.rglob("*")):
            if f.is_file():
                zf.write(f, f.relative_to(unzip).as_posix())
    inputs = lambda t: {"delta": 0.02 * np.sin(3 * t), "delta_dot": 0.06 * np.cos(3 * t), "v": 3.0}
    outs = ns.outputs_of("LuGreTire")
    assert np.array_equal(ns.run_cs(rebuilt, inputs, outs, n=300), ns.run_cs(src, inputs, outs, n=300))


@pytest.mark.parametrize("block", ns.BLOCKS)
def test_integer_build_declares_each_enumeration_as_an_integer(block, tmp_path):
    """For importers without Enumerations: same GUID, binary and value references; each Enumeration becomes an
    Integer whose min/max are its item values and whose description lists the items."""
    source = ns.native_fmus()[block, 2]
    variant = build_native.integer_variant(source, tmp_path)
    assert validate_fmu(str(variant)) == []
    md, original = read_model_description(str(variant)), read_model_description(str(source))
    assert md.guid == original.guid and not md.typeDefinitions
    with zipfile.ZipFile(source) as a, zipfile.ZipFile(variant) as b:
        binary = f"binaries/linux64/{block}.so"
        assert a.read(binary) == b.read(binary)
    enumerations = [v for v in original.modelVariables if v.type == "Enumeration"]
    assert enumerations or block == "SteeringColumn"
    by_name = {v.name: v for v in md.modelVariables}
    assert [(v.name, v.valueReference) for v in md.modelVariables] == \
        [(v.name, v.valueReference) for v in original.modelVariables]
    for v in enumerations:
        items = [(i.name, int(i.value)) for i in v.declaredType.items]
        integer = by_name[v.name]
        assert integer.type == "Integer" and integer.start == v.start
        assert (int(integer.min), int(integer.max)) == (items[0][1], items[-1][1])
        assert integer.description.endswith("(Integer: " + ", ".join(f"{k} = {n}" for n, k in items) + ")")

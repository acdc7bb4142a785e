"""certify: our FMUs pass their contracts' reference cases, a subtly wrong column fails; check-block on the
vendor-style FMUs; the committed cases are what fmus/make_cases.py computes from models/."""
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.blocks import check_block
from cosim.certify import case_names, cases_dir, certify, read_csv

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "vendor"))
sys.path.insert(0, str(ROOT / "tests" / "fixtures"))
from cosim_testkit import run_cli  # noqa: E402
from kit import TIRE_PORTS, vendor_fmus  # noqa: E402

BLOCKS = ("SteeringColumn", "LuGreTire", "EpsEcu")
BUILDS = ("python", "native/fmi2", "native/fmi3")


@pytest.mark.parametrize("build", BUILDS)
@pytest.mark.parametrize("block", BLOCKS)
def test_our_fmus_pass_every_reference_case(fmu_dir, block, build):
    results = certify(block, fmu_dir / build / f"{block}.fmu")
    assert results and all(r.passed and not r.problem and not r.warnings for r in results), results
    assert all(error <= tolerance for r in results for _, error, tolerance, _ in r.outputs)


def test_certify_cli_passes_for_our_column(fmu_dir):
    r = run_cli("certify", "SteeringColumn", fmu_dir / "native" / "fmi2" / "SteeringColumn.fmu")
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert "case resonance: pass" in lines
    assert any(line.split()[:3] == ["tau_torsion", "max", "error"] and line.endswith("ok") for line in lines)
    assert lines[-1] == "SteeringColumn.fmu passes 2 of 2 reference cases of block SteeringColumn"


def test_certify_fails_for_a_ten_percent_stiffer_torsion_bar(fmu_dir):
    r = run_cli("certify", "SteeringColumn", vendor_fmus()["column_stiff"])
    assert r.returncode == 1
    assert "case resonance: FAIL" in r.stdout and "case loaded: FAIL" in r.stdout
    torsion = [line for line in r.stdout.splitlines() if line.strip().startswith("tau_torsion")]
    assert torsion and all(line.endswith("FAIL") for line in torsion)
    error = float(torsion[0].split()[3])
    assert error > 0.1  # N.m: far outside the 1e-6 of the peak, not a rounding matter
    assert r.stdout.splitlines()[-1] == "column_stiff.fmu FAILS 0 of 2 reference cases of block SteeringColumn"


def test_certify_vendor_tire_through_port_map_and_units(fmu_dir):
    results = certify("LuGreTire", vendor_fmus()["tire_vendor_units"], TIRE_PORTS)
    assert [r.name for r in results] == ["speeds", "standstill"] and all(r.passed for r in results)


def test_certify_refuses_a_forbidden_feedthrough_and_warns_on_missing_units(fmu_dir):
    results = certify("SteeringColumn", vendor_fmus()["column_forbidden"])
    assert not any(r.passed for r in results)
    assert "'omega_s' depends directly on input 'tau_motor'" in results[0].problem
    results = certify("SteeringColumn", vendor_fmus()["column_nounits"])
    assert all(r.passed for r in results)
    assert any(w.startswith("components.dut: column_nounits.fmu declares no unit for 12 contract port(s)")
               and "tau_torsion [N.m]" in w for w in results[0].warnings)


def test_check_block_on_vendor_fmus(fmu_dir):
    fmus = vendor_fmus()
    check = check_block("SteeringColumn", fmus["column_nodeps"])
    assert check.verdict == "drop-in"
    assert check.notes == ["warning: no output dependencies declared for theta_sw, omega_sw, alpha_sw, theta_s, omega_s, "
                     "torsion, tau_torsion, delta, delta_dot; the master couples them with the contract's "
                     "feedthrough (theta_sw <- none; omega_sw <- none; alpha_sw <- tau_driver; theta_s <- none; "
                     "omega_s <- none; torsion <- none; tau_torsion <- none; delta <- none; delta_dot <- none)"]
    r = run_cli("check-block", "SteeringColumn", fmus["column_nounits"])
    assert r.returncode == 1
    assert "unverified: no unit declared; assumed N.m" in r.stdout.splitlines()[1]
    assert r.stdout.splitlines()[-1] == ("column_nounits.fmu is a drop-in only if its unverified ports are in the "
                                         "contract's units (unverified) for block SteeringColumn")
    r = run_cli("check-block", "SteeringColumn", fmus["column_forbidden"])
    assert r.returncode == 1
    assert ("FAIL: output 'omega_s' depends directly on input 'tau_motor', which the contract does not allow "
            "(omega_s <- none); it would close the loop SteeringColumn.tau_motor -> SteeringColumn.omega_s -> "
            "EpsEcu.omega_s_meas -> EpsEcu.tau_motor -> SteeringColumn.tau_motor with no delay in SteeringColumn"
            ) in r.stdout.splitlines()
    assert r.stdout.splitlines()[-1] == "column_forbidden.fmu is NOT a drop-in for block SteeringColumn"
    ports = ",".join(f"{k}={v}" for k, v in TIRE_PORTS.items())
    r = run_cli("check-block", "LuGreTire", fmus["tire_vendor_units"], "--ports", ports)
    assert r.returncode == 0, r.stdout
    assert r.stdout.splitlines()[1].split() == ["delta", "inp", "steer_deg", "yes", "input", "Real", "deg", "(rad)",
                                                "ok"]
    r = run_cli("check-block", "LuGreTire", fmus["tire_vendor_units"], "--ports", "delt=steer_deg")
    assert r.returncode == 2
    assert r.stderr.strip() == ("error: --ports.delt: 'delt' is not a port of block LuGreTire "
                                "(did you mean 'delta' or 'delta_dot' or 'beta'?)")


@pytest.mark.parametrize("block", BLOCKS)
def test_committed_cases_are_what_the_generator_computes_from_models(block):
    from fmus.make_cases import generate
    files = generate(block)
    assert sorted(files) == sorted(p.name for p in cases_dir(block).iterdir())
    for name, text in files.items():
        committed = (cases_dir(block) / name).read_text()
        if name.endswith(".opt"):
            assert text == committed, name
            continue
        header, rows = read_csv(cases_dir(block) / name)
        assert text.splitlines()[0] == ",".join(header)
        fresh = np.array([[float(x) for x in line.split(",")] for line in text.strip().splitlines()[1:]])
        assert np.allclose(fresh, rows, rtol=1e-9, atol=1e-12), name


def test_cases_exercise_the_physics():
    """The column case rings at the torsional mode, the tire sticks at standstill, the ECU runs every mode."""
    from models.ecu import MODE_NAMES as MODES
    from fmus.make_cases import column_resonance_hz
    assert case_names("EpsEcu") == sorted(f"mode_{m}" for m in MODES)
    header, ref = read_csv(cases_dir("SteeringColumn") / "resonance_ref.csv")
    t, torsion = ref[:, 0], ref[:, header.index("torsion")]
    free = t > 0.6  # released: the twist rings at the torsional mode
    crossings = np.sum(np.diff(np.sign(torsion[free])) != 0) / 2 / (t[free][-1] - t[free][0])
    assert crossings == pytest.approx(column_resonance_hz(), rel=0.05)
    header, ref = read_csv(cases_dir("LuGreTire") / "standstill_ref.csv")
    assert np.max(np.abs(ref[:, header.index("M_st")])) > 1.0  # N.m of sticking torque at v = 0
    assert np.max(np.abs(ref[:, header.index("M_sa")])) == 0.0

"""certify: our FMUs pass every case of every profile (the ECU in every mode but `off`, which is no assist
controller); a subtly wrong column fails; the vendor ECU passes its profile and two wrong ones fail;
check-block by profile; the certificate files; the committed cases are bounded and are what
fmus/make_cases.py computes from models/ (compared at a tolerance, not at the last digits)."""
import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

import cosim
from cosim.blocks import check_block
from cosim.apps.certify import cases_dir, certify, load_cases, read_csv, sample_tolerance

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "vendor"))
sys.path.insert(0, str(ROOT / "tests" / "fixtures"))
from cosim_testkit import run_cli  # noqa: E402
from kit import ECU_PORTS, TIRE_PORTS, vendor_fmus  # noqa: E402

BLOCKS = ("SteeringColumn", "LuGreTire", "EpsEcu")
BUILDS = ("python", "native/fmi2", "native/fmi3")
MODES = ("off", "state_feedback", "observer_known_inputs", "extended_observer", "assist_preserving",
         "decoupled_observer")
ECU_PORT_ARG = ",".join(f"{k}={v}" for k, v in ECU_PORTS.items())


@pytest.mark.parametrize("build", BUILDS)
@pytest.mark.parametrize("block", BLOCKS)
def test_our_fmus_pass_every_case(fmu_dir, block, build):
    cert = certify(block, fmu_dir / build / f"{block}.fmu")
    assert cert.passed and not cert.not_run, cert
    assert [r.name for r in cert.results] == [c.name for c in load_cases(block)]   # every case ran
    assert all(not r.problem and not r.warnings for r in cert.results)
    assert all(c.passed for r in cert.results for c in r.checks)


@pytest.mark.parametrize("build", BUILDS)
@pytest.mark.parametrize("mode", MODES)
def test_our_ecus_pass_every_case_in_every_mode_but_off(fmu_dir, build, mode):
    """Acceptance runs the ECU as configured; mode off (u = 0) is the open-loop column, which rings and keeps its
    resonance: exactly those requirements fail, every equivalence case still passes."""
    cert = certify("EpsEcu", fmu_dir / build / "EpsEcu.fmu", parameters={"mode": mode})
    failed = {r.name: [c.name for c in r.checks if not c.passed] for r in cert.results if not r.passed}
    if mode != "off":
        assert cert.passed and not failed, failed
        return
    assert failed == {"frequency_response": ["resonance_peak_db"],
                      "release": ["omega_sw_sign_changes", "omega_sw_settle_time"]}
    peak = next(c for r in cert.results for c in r.checks if c.name == "resonance_peak_db")
    assert peak.value > 20.0   # dB: the 11.3 Hz torsional resonance, about 25.7 dB open loop


def test_certify_cli_passes_for_our_column(fmu_dir):
    r = run_cli("certify", "SteeringColumn", fmu_dir / "native" / "fmi2" / "SteeringColumn.fmu")
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert "case resonance: pass" in lines
    assert any(line.split()[:3] == ["tau_torsion", "max", "error"] and " ok " in line for line in lines)
    assert lines[-1] == "SteeringColumn.fmu passes 2 of 2 cases of block SteeringColumn"


def test_certify_fails_for_a_ten_percent_stiffer_torsion_bar(fmu_dir):
    r = run_cli("certify", "SteeringColumn", vendor_fmus()["column_stiff"])
    assert r.returncode == 1
    assert "case resonance: FAIL" in r.stdout and "case loaded: FAIL" in r.stdout
    torsion = [line for line in r.stdout.splitlines() if line.strip().startswith("tau_torsion")]
    assert torsion and all(" FAIL " in line for line in torsion)
    error = float(torsion[0].split()[3])
    assert error > 0.1  # N.m: far outside the per-sample 1e-6 of the local magnitude, not a rounding matter
    assert r.stdout.splitlines()[-1] == "column_stiff.fmu FAILS 0 of 2 cases of block SteeringColumn"


def test_certify_vendor_tire_through_port_map_and_units(fmu_dir):
    cert = certify("LuGreTire", vendor_fmus()["tire_vendor_units"], TIRE_PORTS)
    assert [r.name for r in cert.results] == ["speeds", "standstill"] and cert.passed


def test_certify_refuses_a_forbidden_feedthrough_and_warns_on_missing_units(fmu_dir):
    cert = certify("SteeringColumn", vendor_fmus()["column_forbidden"])
    assert not cert.passed and not cert.results
    assert cert.problem.startswith("column_forbidden.fmu meets no profile of block SteeringColumn (complete: "
                                   "a forbidden feedthrough)")
    cert = certify("SteeringColumn", vendor_fmus()["column_nounits"])
    assert cert.passed
    assert any(w.startswith("components.dut: column_nounits.fmu declares no unit for 12 contract port(s)")
               and "tau_torsion [N.m]" in w for w in cert.results[0].warnings)


def test_vendor_ecu_passes_the_assist_controller_profile(fmu_dir):
    r = run_cli("certify", "EpsEcu", vendor_fmus()["ecu"], "--ports", ECU_PORT_ARG)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "profiles: assist_controller (met), torque_observer (not met)"
    assert [line for line in lines if line.startswith("case ")] == [
        "case dc_gain (profile assist_controller): pass", "case frequency_response (profile assist_controller): pass",
        "case release (profile assist_controller): pass"]
    assert ("not run: case state_feedback (design state_feedback: it names no design (--design NAME runs the case "
            "of the design it implements))") in lines
    assert lines[-1] == "acme_ecu.fmu passes 3 of 3 cases of block EpsEcu (profile assist_controller)"
    # it implements the paper's state feedback: its equivalence case passes too, through deg/s, deg and kN.m
    cert = certify("EpsEcu", vendor_fmus()["ecu"], ECU_PORTS, designs=["state_feedback"])
    assert cert.passed and [r.name for r in cert.results][0] == "state_feedback"
    tau_motor = cert.results[0].checks[0]
    assert tau_motor.name == "tau_motor" and tau_motor.value < 1e-9   # N.m, at every sample


@pytest.mark.parametrize("variant, failing", [
    ("ecu_no_damping", {"frequency_response": ["resonance_peak_db"],
                        "release": ["omega_sw_sign_changes", "omega_sw_settle_time"]}),
    ("ecu_twist_flipped", {"dc_gain": ["assist_gain"], "release": ["omega_sw_sign_changes"]})])
def test_wrong_vendor_ecus_fail(fmu_dir, variant, failing):
    cert = certify("EpsEcu", vendor_fmus()[variant], ECU_PORTS)
    assert not cert.passed
    assert {r.name: [c.name for c in r.checks if not c.passed] for r in cert.results if not r.passed} == failing


def test_certificate_files(fmu_dir, tmp_path):
    out = tmp_path / "cert"
    r = run_cli("certify", "EpsEcu", vendor_fmus()["ecu_no_damping"], "--ports", ECU_PORT_ARG, "--out", out)
    assert r.returncode == 1
    data = json.loads((out / "certificate.json").read_text())
    assert data["passed"] is False and data["profiles"]["assist_controller"]["met"] is True
    assert [c["name"] for c in data["cases"]] == ["dc_gain", "frequency_response", "release"]
    assert len(data["sha256"]) == 64 and len(data["not_run"]) == 7
    suites = {s.get("name"): s for s in ET.parse(out / "junit.xml").getroot()}
    acceptance = suites["EpsEcu.acceptance"]
    assert [acceptance.get(k) for k in ("tests", "failures", "skipped")] == ["4", "2", "1"]   # torque_estimation
    failures = [c.get("name") for c in acceptance if c.find("failure") is not None]
    assert failures == ["frequency_response", "release"]
    assert suites["EpsEcu.equivalence"].get("skipped") == "6"
    r = run_cli("certify", "EpsEcu", vendor_fmus()["ecu"], "--ports", ECU_PORT_ARG, "--design", "no_such")
    assert r.returncode == 2 and r.stderr.startswith("error: --design: block EpsEcu has no equivalence case of "
                                                     "design 'no_such' (designs: assist_preserving,")


def test_check_block_on_vendor_fmus(fmu_dir):
    fmus = vendor_fmus()
    check = check_block("SteeringColumn", fmus["column_nodeps"])
    assert check.verdict == "drop-in"
    assert check.notes == ["warning: no output dependencies declared for theta_sw, omega_sw, alpha_sw, theta_s, "
                           "omega_s, torsion, tau_torsion, delta, delta_dot; the master couples them with the "
                           "contract's feedthrough (theta_sw <- none; omega_sw <- none; alpha_sw <- tau_driver; "
                           "theta_s <- none; omega_s <- none; torsion <- none; tau_torsion <- none; delta <- none; "
                           "delta_dot <- none)"]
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


def test_check_block_reports_the_profiles_an_ecu_meets(fmu_dir):
    r = run_cli("check-block", "EpsEcu", vendor_fmus()["ecu"], "--ports", ECU_PORT_ARG)
    assert r.returncode == 0, r.stdout
    lines = r.stdout.splitlines()
    assert "tau_driver_hat    out  tau_driver_hat    no       -          -     - (N.m)          absent: missing; " \
           "needed by profile torque_observer" in lines
    assert lines[-4:] == ["profile            result", "assist_controller  met",
                          "torque_observer    not met: no output omega_sw_hat; no output omega_s_hat; no output "
                          "torsion_hat; no output tau_driver_hat; no output tau_load_hat",
                          "acme_ecu.fmu is a drop-in for block EpsEcu, profile assist_controller"]
    r = run_cli("check-block", "EpsEcu", vendor_fmus()["ecu"], "--ports", ECU_PORT_ARG, "--profile",
                "torque_observer")
    assert r.returncode == 1 and r.stdout.splitlines()[-1] == "acme_ecu.fmu is NOT a drop-in for block EpsEcu"
    r = run_cli("check-block", "EpsEcu", fmu_dir / "native" / "fmi2" / "EpsEcu.fmu")
    assert r.returncode == 0 and r.stdout.splitlines()[-1] == (
        "EpsEcu.fmu is a drop-in for block EpsEcu, profile assist_controller, torque_observer")


def test_per_sample_tolerance_follows_the_signal():
    t = np.arange(0.0, 1.0, 0.005)
    ref = np.where(t < 0.5, 1e-3, 1.0) * np.sin(2 * np.pi * 5 * t)
    tol = sample_tolerance(ref, 0.005, 1e-6, 1e-9, 0.05)
    assert np.all(tol[t < 0.45] <= 2.1e-9) and np.all(tol[t > 0.55] > 3e-7)   # small where the signal is small
    # a case whose reference grows large at its end, and an output that stays 0 for most of it: the old
    # criterion, a fraction of the case's peak, passed it; the per-sample one does not
    ref = np.where(t < 0.9, 1e-3, 1e3) * np.sin(2 * np.pi * 5 * t)
    late = np.where(t < 0.9, 0.0, ref)
    assert np.max(np.abs(late - ref)) <= 1e-6 * np.max(np.abs(ref)) + 1e-9
    assert np.any(np.abs(late - ref) > sample_tolerance(ref, 0.005, 1e-6, 1e-9, 0.05))


def _generated(block):
    from fmus.make_cases import generate
    return generate(block)


@pytest.mark.parametrize("block", BLOCKS)
def test_committed_cases_are_what_the_generator_computes_from_models(block):
    """Compared at what the physics fixes, not at the last digits: another numpy/scipy may round differently."""
    files = _generated(block)
    assert sorted(files) == sorted(p.name for p in cases_dir(block).iterdir())
    for name, text in files.items():
        committed = (cases_dir(block) / name).read_text()
        if name.endswith(".yaml"):
            assert yaml.safe_load(text) == yaml.safe_load(committed), name
            continue
        header, rows = read_csv(cases_dir(block) / name)
        assert text.splitlines()[0] == ",".join(header)
        fresh = np.array([[float(x) for x in line.split(",")] for line in text.strip().splitlines()[1:]])
        scale = np.max(np.abs(rows), axis=0)
        assert np.all(np.abs(fresh - rows) <= 1e-9 * scale + 1e-15), name


@pytest.mark.parametrize("block", BLOCKS)
def test_committed_references_are_bounded_and_exact(block):
    """No reference value beyond what the physics reaches; every number reads back as written (shortest repr)."""
    for path in cases_dir(block).glob("*.csv"):
        header, rows = read_csv(path)
        assert np.all(np.isfinite(rows)) and np.max(np.abs(rows[:, 1:])) <= 1e3, path.name
        for line in path.read_text().splitlines()[1:3]:
            assert all(repr(float(x)) == x for x in line.split(",")), line


def test_the_generator_follows_the_masters_order(fmu_dir):
    """make_cases steps the ECU's closed loop as the master does: column, ECU, tire (Gauss-Seidel)."""
    from fmus.make_cases import ORDER
    for case in load_cases("EpsEcu"):
        data = json.loads(json.dumps(case.scenario))
        data["components"]["dut"] = {"block": "EpsEcu"}
        plan = cosim.build_plan(cosim.from_dict(data, base_dir=case.folder))
        assert plan.order == [c for c in ORDER if c in plan.components], case.name


def test_cases_exercise_the_physics():
    """The column case rings at the torsional mode, the tire sticks at standstill, every ECU design has an
    equivalence case in closed loop that commands torque (but off), and the references stay bounded."""
    from fmus.make_cases import column_resonance_hz
    cases = {c.name: c for c in load_cases("EpsEcu")}
    assert sorted(c.design for c in cases.values() if c.kind == "equivalence") == sorted(MODES)
    assert sorted(n for n, c in cases.items() if c.kind == "acceptance") == [
        "dc_gain", "frequency_response", "release", "torque_estimation"]
    for mode in MODES:
        header, ref = read_csv(cases_dir("EpsEcu") / f"{mode}_ref.csv")
        u = np.max(np.abs(ref[:, header.index("dut.tau_motor")]))
        assert (u == 0.0) if mode == "off" else (0.01 < u < 10.0), (mode, u)   # N.m
    header, ref = read_csv(cases_dir("SteeringColumn") / "resonance_ref.csv")
    t, torsion = ref[:, 0], ref[:, header.index("dut.torsion")]
    free = t > 0.6  # released: the twist rings at the torsional mode
    crossings = np.sum(np.diff(np.sign(torsion[free])) != 0) / 2 / (t[free][-1] - t[free][0])
    assert crossings == pytest.approx(column_resonance_hz(), rel=0.05)
    header, ref = read_csv(cases_dir("LuGreTire") / "standstill_ref.csv")
    assert np.max(np.abs(ref[:, header.index("dut.M_st")])) > 1.0  # N.m of sticking torque at v = 0
    assert np.max(np.abs(ref[:, header.index("dut.M_sa")])) == 0.0


def test_the_block_catalog_in_docs_is_current():
    """docs/blocks.md is what `cosim blocks` writes from the contracts and the registry's implementations."""
    from cosim.apps.catalog import catalog
    assert catalog() == (ROOT / "docs" / "blocks.md").read_text()
    assert "| observer_poles | [-300, -330, -360] | the known-input observer's 3 poles, 1/s, each < 0. |" in catalog()

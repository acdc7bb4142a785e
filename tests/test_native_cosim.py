"""The generic master (cosim/, another engineer's) runs the paper's Fig. 7 set-up with the native FMUs
(`backend: native`, FMI 2.0 and FMI 3.0) and gets the pythonfmu results (tolerance 1e-9 of each signal's
peak, as in test_native_agreement)."""
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "native"))
import native_support as ns  # noqa: E402

cosim = pytest.importorskip("cosim")

OUTPUTS = ["column.omega_sw", "column.tau_torsion", "tire.tau_load", "ecu.tau_motor", "ecu.tau_driver_hat",
           "ecu.tau_load_hat"]


def scenario(backend, fmi_version=2):
    extra = {"backend": "python"} if backend == "python" else {"backend": "native", "fmi_version": fmi_version}
    return {
        "name": f"native_{backend}_{fmi_version}",
        "components": {"column": {"block": "SteeringColumn", **extra}, "tire": {"block": "LuGreTire", **extra},
                       "ecu": {"block": "EpsEcu", "parameters": {"mode": "extended_observer"}, **extra}},
        "connections": [{"from": "column.delta", "to": "tire.delta"},
                        {"from": "column.delta_dot", "to": "tire.delta_dot"},
                        {"from": "tire.tau_load", "to": "column.tau_load"},
                        {"from": "column.omega_s", "to": "ecu.omega_s_meas"},
                        {"from": "column.tau_torsion", "to": "ecu.tau_torsion_meas"},
                        {"from": "ecu.tau_motor", "to": "column.tau_motor"}],
        "inputs": [{"to": "column.tau_driver", "type": "driver_profile", "amplitude": 1.0, "t_release": 1.5},
                   {"to": "tire.v", "type": "constant", "value": 10 / 3.6}],
        "run": {"stop": 2.0, "step": 0.001, "algorithm": "gauss_seidel", "output_interval": 0.001,
                "outputs": OUTPUTS, "input_derivatives": 0},  # the pythonfmu FMUs hold their inputs
    }


@pytest.fixture(scope="module")
def fmu_tree(python_fmus, tmp_path_factory, request):
    """EPS_FMU_DIR with the current pythonfmu build and the native FMUs of this test session."""
    root = tmp_path_factory.mktemp("fmus")
    (root / "python").mkdir()
    for block, path in python_fmus.items():
        shutil.copy(path, root / "python" / f"{block}.fmu")
    for (block, version), path in ns.native_fmus().items():
        (root / "native" / f"fmi{version}").mkdir(parents=True, exist_ok=True)
        shutil.copy(path, root / "native" / f"fmi{version}" / f"{block}.fmu")
    return root


def test_cosim_run_native_backend_equals_python(fmu_tree, monkeypatch):
    if not hasattr(cosim, "run"):
        pytest.skip("cosim.run does not exist")
    monkeypatch.setenv("EPS_FMU_DIR", str(fmu_tree))
    keys = (("python", 2), ("native", 2), ("native", 3))
    for backend, version in keys:
        plan = cosim.build_plan(cosim.from_dict(scenario(backend, version)))
        comps = plan.components.values() if isinstance(plan.components, dict) else plan.components
        expected = fmu_tree / ("python" if backend == "python" else f"native/fmi{version}")
        assert all(c.path.parent == expected for c in comps)
    results = {key: cosim.run(scenario(*key)) for key in keys}
    for key, r in results.items():
        assert r.ok, (key, r.error)
    ref = np.column_stack([results["python", 2].values(n) for n in OUTPUTS])
    assert np.max(np.abs(ref[:, 0])) > 0.1
    for key in (("native", 2), ("native", 3)):
        got = np.column_stack([results[key].values(n) for n in OUTPUTS])
        assert got.shape == ref.shape
        assert ns.rel_err(got, ref).max() < 1e-9, (key, ns.rel_err(got, ref))

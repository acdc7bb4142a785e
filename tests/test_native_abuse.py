"""Call-sequence abuse of the native FMUs, each case in its own process of the C host
(tests/native/fmu_host.c), so that a crash is a failure: every abusive call must return an error status,
log a message naming the problem, and (where FMI allows) leave the instance usable after Reset.
Plus the C host's smoke run without Python in the process, and the memory check of 1000 instance cycles."""
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

sys.path.insert(0, str(Path(__file__).parent / "native"))
import native_support as ns  # noqa: E402

# scenarios of fmu_host.c run on every block (the column's ports, the tire's, the ECU's)
COMMON = """dostep_before_init getter_before_init exit_init_twice enter_init_twice fixed_param_after_init set_output
wrong_vr_get wrong_vr_set null_vr null_value null_component double_free garbage_component negative_step zero_step
nan_step nan_input inf_input invalid_parameter error_state_is_sticky step_after_terminate foreign_state
garbage_state freed_state truncated_state corrupted_state foreign_bytes state_roundtrip wrong_token
me_call_on_cs cs_call_on_me wrong_nx nan_state no_such_type unsupported_directional""".split()
FMI3_ONLY = ["nvalues_mismatch"]
ENUM = ["enum_out_of_range", "tunable_in_ct_mode"]

PORTS = {  # input, output, a fixed parameter with rule positive, enumeration (vr, items)
    "SteeringColumn": ("tau_driver", "theta_sw", "Jv", None),
    "LuGreTire": ("delta", "tau_load", "L", "kappa_nu_mode"),
    "EpsEcu": ("omega_s_meas", "omega_sw_hat", "Jv", "mode"),
}


def host_args(block, version):
    path = ns.native_fmus()[block, version]
    md = read_model_description(str(path))
    vr = {v.name: v for v in md.modelVariables}
    inp, out, pos, enum = PORTS[block]
    args = [f"input={vr[inp].valueReference}", f"output={vr[out].valueReference}",
            f"fixed={vr[pos].valueReference}", f"positive={vr[pos].valueReference}",
            f"nx={len(md.derivatives)}"]
    if enum:
        args += [f"enum={vr[enum].valueReference}", f"items={len(vr[enum].declaredType.items)}"]
    return [ns.binary_of(path), version, ns.token_of(path)], args


def cases():
    out = []
    for block in PORTS:
        for version in ns.VERSIONS:
            names = COMMON + (FMI3_ONLY if version == 3 else [])
            if PORTS[block][3]:
                names = names + ENUM
            out += [(block, version, n) for n in names]
    return out


CASES = cases()


def test_at_least_twenty_distinct_abuses():
    assert len(set(COMMON + FMI3_ONLY + ENUM)) >= 20 and len(CASES) > 200


@pytest.mark.parametrize("block,version,name", CASES, ids=[f"{b}-fmi{v}-{n}" for b, v, n in CASES])
def test_abuse_returns_error_and_never_crashes(block, version, name):
    head, tail = host_args(block, version)
    done = ns.run_host("abuse", *head, name, *tail)
    assert done.returncode >= 0, f"crashed with signal {-done.returncode}: {done.stdout}{done.stderr}"
    assert done.returncode == 0 and done.stdout.startswith(f"PASS {name}"), done.stdout + done.stderr


def test_the_abuse_checks_can_fail():
    """A scenario told the wrong rule must fail: the host really compares the logged message."""
    head, tail = host_args("SteeringColumn", 2)
    md = read_model_description(str(ns.native_fmus()["SteeringColumn", 2]))
    jc = next(v.valueReference for v in md.modelVariables if v.name == "Jc")  # rule nonnegative
    tail = [a for a in tail if not a.startswith("positive=")] + [f"positive={jc}"]
    done = ns.run_host("abuse", *head, "invalid_parameter", *tail)
    assert done.returncode == 1 and "Jc = -1: must be >= 0 (rule: nonnegative)" in done.stdout


@pytest.mark.parametrize("version", ns.VERSIONS)
def test_c_host_steps_the_column_without_python(version):
    """dlopen + instantiate + initialize + torque step + free, in a process without Python; the value equals
    the one fmpy gets from the same binary."""
    head, _ = host_args("SteeringColumn", version)
    done = ns.run_host("smoke", *head, "0=1.0", "steps=200", "get=3")
    assert done.returncode == 0, done.stdout + done.stderr
    value = float(re.search(r"value (\S+)", done.stdout).group(1))
    assert np.isfinite(value) and value > 0.01  # a positive driver torque turns the wheel
    via_fmpy = ns.run_cs(ns.native_fmus()["SteeringColumn", version], lambda t: {"tau_driver": 1.0},
                         ["theta_sw"], n=200, params={"tau_driver": 1.0})[-1, 0]
    assert value == via_fmpy


@pytest.mark.parametrize("block", list(PORTS))
@pytest.mark.parametrize("version", ns.VERSIONS)
def test_c_host_model_exchange_derivatives(block, version):
    head, tail = host_args(block, version)
    nx = int(next(a for a in tail if a.startswith("nx=")).split("=")[1])
    inp = next(a for a in tail if a.startswith("input=")).split("=")[1]
    if block == "LuGreTire":
        inp = "1"  # delta_dot: at standstill only the sticking state moves
    done = ns.run_host("smoke", *head, f"{inp}=0.5", "me=1", f"nx={nx}")
    assert done.returncode == 0, done.stdout + done.stderr
    dx = [float(x) for x in done.stdout.split("derivatives")[1].split()]
    assert len(dx) == nx and all(np.isfinite(dx)) and any(d != 0 for d in dx)


# RSS moves in pages and the allocator grows its heap in chunks (measured here: 0 to 68 KiB between 100 and
# 1000 cycles, flat up to 20000 cycles); 1000 leaked instances add 1.4 to 2.5 MiB.
MEMORY_BOUND_KIB = 256


@pytest.mark.parametrize("block", list(PORTS))
@pytest.mark.parametrize("version", ns.VERSIONS)
def test_no_memory_growth_over_1000_instance_cycles(block, version):
    """Each cycle: instantiate, initialize, 10 steps, get/serialize/deserialize/set FMU states (one left
    for FreeInstance to release), terminate, free. RSS from /proc/self/statm after 100 and after 1000."""
    head, tail = host_args(block, version)
    inp = next(a for a in tail if a.startswith("input="))
    done = ns.run_host("memory", *head, "cycles=1000", inp)
    assert done.returncode == 0, done.stdout + done.stderr
    m = re.search(r"rss_kib_after_100 (\d+) rss_kib_after_1000 (\d+)", done.stdout)
    growth = int(m.group(2)) - int(m.group(1))
    print(f"{block} FMI {version}: RSS {m.group(1)} KiB after 100 cycles, {m.group(2)} KiB after 1000")
    assert growth < MEMORY_BOUND_KIB


def test_the_memory_check_sees_a_leak():
    """Leaking the instances (no FreeInstance) must show up, or the bound above proves nothing."""
    head, tail = host_args("EpsEcu", 2)
    inp = next(a for a in tail if a.startswith("input="))
    done = ns.run_host("memory", *head, "cycles=1000", inp, "leak=1")
    m = re.search(r"rss_kib_after_100 (\d+) rss_kib_after_1000 (\d+)", done.stdout)
    assert int(m.group(2)) - int(m.group(1)) > MEMORY_BOUND_KIB


# --- parameter validation at exitInitializationMode, message names the parameter and the rule ----------

INVALID = [
    ("SteeringColumn", {"Jv": -1.0}, "invalid parameter Jv = -1: must be > 0 (rule: positive)"),
    ("SteeringColumn", {"Bv": -0.5}, "invalid parameter Bv = -0.5: must be >= 0 (rule: nonnegative)"),
    ("LuGreTire", {"zeta_R": 0.2}, "zeta_L, zeta_R = 0.0030000000000000001, 0.20000000000000001: must satisfy "
                                   "0 < zeta_L < zeta_R < L = 0.14999999999999999"),
    ("LuGreTire", {"sigma0y": 0.0}, "invalid parameter sigma0y = 0: must be > 0 (rule: positive)"),
    ("EpsEcu", {"N2": -17.0}, "invalid parameter N2 = -17: must be > 0 (rule: positive)"),
]


@pytest.mark.parametrize("version", ns.VERSIONS)
@pytest.mark.parametrize("block,params,message", INVALID, ids=[f"{b}-{list(p)[0]}" for b, p, _ in INVALID])
def test_invalid_parameter_fails_exit_initialization_with_its_rule(block, version, params, message):
    f = ns.Fmu(ns.native_fmus()[block, version])
    with pytest.raises(Exception, match="ExitInitializationMode"):
        f.init(**params)
    assert any(message in m for m in f.messages), f.messages
    f.fmu.reset()  # usable again: valid parameters initialize and step
    f.init()
    f.step(0.0, 1e-3)
    assert np.all(np.isfinite(f.get(ns.outputs_of(block))))
    f.fmu.freeInstance()


@pytest.mark.parametrize("version", ns.VERSIONS)
def test_tunable_mode_changes_in_step_mode_but_fixed_parameters_do_not(version):
    f = ns.Fmu(ns.native_fmus()["EpsEcu", version])
    f.init()
    f.set(mode=2)  # tunable: allowed between steps
    f.step(0.0, 1e-3)
    with pytest.raises(Exception):
        f.set(**{"K[1]": 0.0})  # fixed
    assert any("K[1] (parameter) is a fixed parameter and cannot change after initialization" in m
               for m in f.messages)
    f.fmu.freeInstance()

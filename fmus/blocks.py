"""One descriptor per block: everything the build, the declarations, the cases and the native build need.

``BLOCKS[name]`` is a ``Block``: the pythonfmu slave (module, class), the FMU variables (a function building the
``BlockDeclaration``, called when first read through fmus.declarations.DECLARATIONS: only the ECU's needs its
default design, scipy), what the native C build adds (``NativeBlock``: physics source, Model Exchange states),
the certification cases' generator (fmus/cases.py) and what cosim must know of its implementations (the
design hook). ``AUXILIARY`` holds FMUs that are not blocks (no contract, Python backend only).

Every consumer reads these: fmus/__init__.py (BLOCKS, AUXILIARY), fmus.declarations (DECLARATIONS),
fmus.builder, fmus.make_cases (BLOCKS), fmus.native.build_native (NATIVE) and fmus.distribution. Adding a block
is one entry here, its contract (fmus/contracts/<Block>.yaml), its physics in models/ and its adapters (the
pythonfmu slave, the C file).

Importing this module imports neither models/ nor the cases: cosim's registry reads the descriptors
(fmus.distribution) at every run, also when the design memo spares it models/ and scipy. What needs models/ is
in the functions that build a declaration, a native description or the cases, which import it when called.
"""
import dataclasses
from functools import lru_cache

from fmus.variables import BlockDeclaration, Var, c_name, contract_vars, params_vars


@dataclasses.dataclass
class NativeBlock:
    """What the C build adds to a block's Python declaration."""
    source: str                 # the physics file in fmus/native/
    params: type                # the models/ dataclass whose validation rules the parameters follow
    states: list                # (state variable, derivative variable, nominal) in state-vector order
    extra: list                 # native-only local variables (states and derivatives without a port)
    linalg: bool = True         # needs eps_linalg (matrix exponential)
    n_x: int = None             # internal state length (default: the continuous states)
    rules: dict = dataclasses.field(default_factory=dict)  # rules of parameters outside ``params``
    tables: object = None       # function -> extra C lines generated from models/ (e.g. the ECU modes)
    derivatives: bool = False   # input derivatives of orders 1-3 (FMI 2), order-1 output derivatives (FMI 2, 3)

    def __post_init__(self):
        if self.n_x is None:
            self.n_x = len(self.states)


@dataclasses.dataclass(frozen=True)
class Block:
    """A block's descriptor; see the module docstring."""
    name: str
    slave: tuple                     # (module, class) of the pythonfmu slave
    declaration: object = None       # function -> BlockDeclaration (None: the slave declares its own)
    native: object = None            # function -> NativeBlock, the native C build (None: Python backend only)
    cases: object = None             # function -> {file name: text} of its certification cases (fmus/cases.py)
    implementation: dict = None      # cosim's implementations entry (design hook, design selector, sampling)


def _local(name, unit, description):
    return Var(name, "local", unit, description, 0.0, variability="continuous")


_DER_UNIT = {"rad": "rad/s", "rad/s": "rad/s2", "m": "m/s", "N.m": "N.m/s", "N.m/s": "N.m/s2"}


def _native_locals(states):
    """The native-only locals of (name, unit, description) states: each state and its time derivative."""
    return ([_local(n, u, d) for n, u, d in states]
            + [_local(f"der({n})", _DER_UNIT[u], f"Time derivative of {n}") for n, u, _ in states])


# --- SteeringColumn ------------------------------------------------------------------------------------------

COLUMN_INITIAL = [
    Var("theta_sw_0", "parameter", "rad", "Initial steering-wheel angle", 0.0),
    Var("theta_s_0", "parameter", "rad", "Initial column angle", 0.0),
    Var("omega_sw_0", "parameter", "rad/s", "Initial steering-wheel speed", 0.0),
    Var("omega_s_0", "parameter", "rad/s", "Initial column speed", 0.0),
]


def _column():
    from models.column import ColumnParams
    from models.params import describe
    return BlockDeclaration(
        "EPS steering column, paper eqs. (1)-(2); exact step for inputs held over the step",
        contract_vars("SteeringColumn")
        + params_vars(describe(ColumnParams)) + COLUMN_INITIAL)


@lru_cache(maxsize=None)
def _column_native():
    from models.column import ColumnParams
    return NativeBlock(
        source="steering_column.c", params=ColumnParams,
        states=[("theta_sw", "omega_sw", 1.0), ("theta_s", "omega_s", 1.0),
                ("omega_sw", "alpha_sw", 1.0), ("omega_s", "alpha_s", 1.0)],
        extra=[_local("alpha_s", "rad/s2", "Column acceleration d(omega_s)/dt (state derivative)")],
        n_x=5, derivatives=True)  # x[4]: tau_driver's rate at the end of the last step


def _column_cases():
    from fmus import cases
    return cases.column_cases()


# --- LuGreTire -----------------------------------------------------------------------------------------------

def _tire():
    from models.params import describe
    from models.tire import KAPPA_NU_MODES, TireParams
    return BlockDeclaration(
        "Modified LuGre tire/road torque about the steering axis (self-aligning + sticking), "
        "paper eqs. (9)-(23); exact exponential step for inputs held over the step",
        contract_vars("LuGreTire")
        + params_vars(describe(TireParams))
        + [Var("kappa_nu_mode", "parameter", "1",
               "kappa/nu of the lumped model: consistent (steady state of the distributed model) "
               "or paper (printed constants; unstable near straight-ahead without the guard)",
               "consistent", enum=KAPPA_NU_MODES)])


_TIRE_STATES = [("zbar_y", "m", "Mean lateral bristle deflection zbar_y, eq. (9)"),
                ("zhat_y", "m", "Moment-weighted bristle deflection zhat_y, eq. (10)"),
                ("z_z", "rad", "Sticking (standstill) bristle state z_z, eq. (19)")]


@lru_cache(maxsize=None)
def _tire_native():
    from models.tire import TireParams
    return NativeBlock(
        source="lugre_tire.c", params=TireParams, linalg=False, n_x=6, derivatives=True,
        states=[(n, f"der({n})", nom) for (n, _, _), nom in zip(_TIRE_STATES, (1e-5, 1e-5, 1e-2))],
        extra=_native_locals(_TIRE_STATES))


def _tire_cases():
    from fmus import cases
    return cases.tire_cases()


# --- EpsEcu --------------------------------------------------------------------------------------------------

@lru_cache(maxsize=None)
def ecu_default():
    """The paper design: the ECU's default gains (``ECU_DEFAULT``)."""
    from models import control
    from models.column import ColumnParams
    return control.design_ecu(ColumnParams())


# The gains' names are models.ecu.GAINS'; here their units and descriptions, per index of the gain.
_PER_OMEGA = ("1/s", "1/s", "1", "N.m/rad", "N.m/rad")           # d(state)/dt per rad/s of omega_s
_PER_TORQUE = ("rad/(N.m.s2)", "rad/(N.m.s2)", "rad/(N.m.s)", "1/s", "1/s")  # per N.m of tau_torsion
# decoupled state [omega_v, omega_s, torsion, tau_v, tau_v', tau_a, tau_a']
_PER_OMEGA_D = ("1/s", "1/s", "1", "N.m/rad", "N.m/(rad.s)", "N.m/rad", "N.m/(rad.s)")
_PER_TORQUE_D = ("rad/(N.m.s2)", "rad/(N.m.s2)", "rad/(N.m.s)", "1/s", "1/s2", "1/s", "1/s2")
_K_STATES = (("omega_sw", "N.m.s/rad"), ("omega_s", "N.m.s/rad"), ("torsion", "N.m/rad"))


def _observer_gain(observer, units):
    return lambda i, j: (units[j][i], f"{observer} observer gain, state {i + 1}, output {j + 1} "
                                      f"(omega_s, tau_torsion)")


ECU_GAIN_META = {   # symbol of models.ecu.GAINS -> function of its index -> (unit, description)
    "K": lambda i: (_K_STATES[i][1], f"LQR gain on {_K_STATES[i][0]} (u = -K x)"),
    "L": lambda i, j: (_PER_OMEGA[i], f"Known-input observer gain, row {i + 1} (y = omega_s)"),
    "Le": _observer_gain("Extended", (_PER_OMEGA, _PER_TORQUE)),
    "Ld": _observer_gain("Decoupled", (_PER_OMEGA_D, _PER_TORQUE_D)),
    "k_ff": lambda: ("1", "Driver-torque feedforward of mode assist_preserving (u = -K x_hat - k_ff tau_v_hat)"),
}
ECU_PAPER_GAINS = ("K", "L", "Le")    # declared before the column parameters, the design's after them


def ecu_gain_vars(symbols, d):
    """The parameters of the gains ``symbols`` (of models.ecu.GAINS), with design d's values as defaults."""
    from models import ecu
    values = ecu.gain_values(d)
    return [Var(name, "parameter", *ECU_GAIN_META[symbol](*index), values[name])
            for symbol in symbols for name, index in ecu.gain_entries(symbol)]


ECU_NOISE = [
    Var("noise_omega_s", "parameter", "rad/s", "Standard deviation of Gaussian noise added to every "
        "omega_s_meas sample the observers read (Co-Simulation; 0 = none)", 0.0, min=0.0),
    Var("noise_tau_torsion", "parameter", "N.m", "Standard deviation of Gaussian noise added to every "
        "tau_torsion_meas sample the observers read (Co-Simulation; 0 = none)", 0.0, min=0.0),
    Var("noise_seed", "parameter", "1", "Seed of the sensor noise (an integer; same seed, same samples)", 1.0),
]


def _ecu_sampling(items):
    return Var(
        "sampling", "parameter", "1", "When the inputs set before a step from t to t + h were sampled "
        "(Co-Simulation): start_of_step (at t, the FMI reading, any master: the observers run to t, the outputs are "
        "for t + h with one sample of computational delay on the command) or end_of_step (at t + h, as a "
        "Gauss-Seidel master gives them when the column steps first)", items[0], enum=items)


def _ecu():
    from models import ecu
    from models.column import ColumnParams
    from models.params import describe
    design_gains = [s for s in ecu.GAINS if s not in ECU_PAPER_GAINS]
    return BlockDeclaration(
        "EPS controller/observer: sampled LQR oscillation damping (default gains: the paper's q1=3, q2=12, "
        "r=1) on measured or estimated states, with a known-input, an extended and a decoupled torque observer",
        contract_vars("EpsEcu")
        + [Var("mode", "parameter", "1", "Control mode: " + "; ".join(
            f"{m} ({ecu.MODE_DESCRIPTIONS[m]})" for m in ecu.MODE_NAMES), "extended_observer",
            variability="tunable", enum=ecu.MODE_NAMES)]
        + ecu_gain_vars(ECU_PAPER_GAINS, ecu_default())
        + params_vars(describe(ColumnParams))
        + ecu_gain_vars(design_gains, ecu_default()) + ECU_NOISE + [_ecu_sampling(ecu.SAMPLING)])


def ecu_mode_table():
    """C lines of the ECU mode table generated from ``models.ecu.MODES`` (index = mode value), its state layout
    and the value references of its gains (``models.ecu.GAINS``)."""
    from models import ecu
    lay = ecu.LAYOUT
    out = ["/* ECU mode table from models/ecu.py MODES (index = mode value, 0 unused) and its state layout */"]
    out += [f"enum {{ ECU_{name.upper()} = {first}, ECU_N_{name.upper()} = {n} }};" for name, (first, n) in lay.items()]
    out.append("enum { " + ", ".join(f"MODE_{m.name.upper()} = {i + 1}" for i, m in enumerate(ecu.MODES)) + " };")
    out.append(f"#define ECU_N_MODES {len(ecu.MODES)}")
    out.append("enum { " + ", ".join(f"SAMPLING_{name.upper()} = {i + 1}" for i, name in enumerate(ecu.SAMPLING)) + " };")
    rows = [(-1, (-1, -1), 0, 0)] + [(ecu.ESTIMATE_OFFSET[m.estimate], ecu.TORQUE_OFFSET[m.torques],
                                      int(m.command), int(m.feedforward)) for m in ecu.MODES]
    out.append("static const int ECU_ESTIMATE_AT[] = {" + ", ".join(str(r[0]) for r in rows) + "};")
    out.append("static const int ECU_DRIVER_TORQUE_AT[] = {" + ", ".join(str(r[1][0]) for r in rows)
               + "};  /* -1: the known input */")
    out.append("static const int ECU_LOAD_TORQUE_AT[] = {" + ", ".join(str(r[1][1]) for r in rows) + "};")
    out.append("static const int ECU_COMMAND_ON[] = {" + ", ".join(str(r[2]) for r in rows) + "};")
    out.append("static const int ECU_FEEDFORWARD[] = {" + ", ".join(str(r[3]) for r in rows) + "};")
    out.append("/* the gains' value references from models/ecu.py GAINS, rows first */")
    for symbol in ecu.GAINS:
        vrs = [f"VR_{c_name(name)}" for name, _ in ecu.gain_entries(symbol)]
        if ecu.GAINS[symbol]:
            out.append(f"enum {{ ECU_N_GAIN_{symbol} = {len(vrs)} }};")
            out.append(f"static const unsigned ECU_GAIN_{symbol}[ECU_N_GAIN_{symbol}] = {{{', '.join(vrs)}}};")
        else:
            out.append(f"#define ECU_GAIN_{symbol} {vrs[0]}")
    return out + [""]


_ECU_STATES = [("x3[1]", "rad/s", "Known-input observer: estimated omega_sw"),
               ("x3[2]", "rad/s", "Known-input observer: estimated omega_s"),
               ("x3[3]", "rad", "Known-input observer: estimated torsion"),
               ("xe[1]", "rad/s", "Extended observer: estimated omega_sw"),
               ("xe[2]", "rad/s", "Extended observer: estimated omega_s"),
               ("xe[3]", "rad", "Extended observer: estimated torsion"),
               ("xe[4]", "N.m", "Extended observer: estimated driver torque"),
               ("xe[5]", "N.m", "Extended observer: estimated load torque"),
               ("xd[1]", "rad/s", "Decoupled observer: estimated omega_sw"),
               ("xd[2]", "rad/s", "Decoupled observer: estimated omega_s"),
               ("xd[3]", "rad", "Decoupled observer: estimated torsion"),
               ("xd[4]", "N.m", "Decoupled observer: estimated driver torque"),
               ("xd[5]", "N.m/s", "Decoupled observer: estimated driver-torque rate"),
               ("xd[6]", "N.m", "Decoupled observer: estimated load torque"),
               ("xd[7]", "N.m/s", "Decoupled observer: estimated load-torque rate")]


@lru_cache(maxsize=None)
def _ecu_native():
    # continuous states x3, xe, xd; held between steps: u, the sampled measurements, the previous sensors
    from models import ecu
    from models.column import ColumnParams
    return NativeBlock(
        source="eps_ecu.c", params=ColumnParams, n_x=ecu.N_INTERNAL, tables=ecu_mode_table,
        rules={"noise_omega_s": "nonnegative", "noise_tau_torsion": "nonnegative"},
        states=[(n, f"der({n})", nom) for (n, _, _), nom in
                zip(_ECU_STATES, (1, 1, 0.01, 1, 1, 0.01, 1, 1, 1, 1, 0.01, 1, 10, 1, 10))],
        extra=_native_locals(_ECU_STATES), derivatives=True)


def _ecu_cases():
    from fmus import cases
    return cases.ecu_cases()


# --- the registry --------------------------------------------------------------------------------------------

BLOCKS = {b.name: b for b in (
    Block("SteeringColumn", ("fmus.steering_column", "SteeringColumn"), _column, _column_native, _column_cases),
    Block("LuGreTire", ("fmus.lugre_tire", "LuGreTire"), _tire, _tire_native, _tire_cases),
    Block("EpsEcu", ("fmus.eps_ecu", "EpsEcu"), _ecu, _ecu_native, _ecu_cases,
          implementation={"design_hook": "models.ecu:design_parameters", "design_selector": "mode",
                          "sampling_parameter": "sampling"}),
)}
AUXILIARY = {b.name: b for b in (
    Block("DriverArm", ("fmus.driver_arm", "DriverArm")),   # the driver arm of the iterated-coupling scenario
)}

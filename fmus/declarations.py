"""Block declarations: every FMU variable (name, causality, unit, rules, dependencies), without pythonfmu.

``DECLARATIONS[block]`` is the single declaration that the pythonfmu slaves register, that ``build.py``
writes into their modelDescription and that the native build turns into C headers. Each is built when first
read: only the ECU's needs its default design (scipy, about 1.5 s to import), which the other blocks' FMUs
would otherwise pay at every load.
"""
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache

from fmus.contracts_io import load_contract
from models import control, ecu
from models.column import ColumnParams
from models.params import describe
from models.tire import KAPPA_NU_MODES, TireParams

@dataclass
class Var:
    """One FMU variable. ``enum`` (item names) makes it an FMI Enumeration, values 1..n."""
    name: str
    causality: str
    unit: str = "1"
    description: str = ""
    start: object = 0.0
    variability: str = None
    min: float = None
    max: float = None
    enum: tuple = None
    depends_on: tuple = ()  # inputs an output depends on directly (direct feedthrough)
    attr: str = field(default=None)

    def __post_init__(self):
        if self.variability is None:
            self.variability = "continuous" if self.causality in ("input", "output") else "fixed"
        if self.attr is None:
            self.attr = self.name.replace("[", "_").replace(",", "_").replace("]", "")


POSITIVE_MIN = math.ulp(0.0)  # the smallest double above 0: rule "positive" as a declared min (FMI's min is inclusive)
RULE_MIN = {"nonnegative": 0.0, "positive": POSITIVE_MIN}


def contract_vars(block):
    """Vars for the contract's ports; each output's direct feedthrough is the contract's ``depends_on``."""
    c = load_contract(block)
    out = [Var(p["name"], "input", p["unit"], p["description"], 0.0, min=p.get("min"), max=p.get("max"))
           for p in c["inputs"]]
    out += [Var(p["name"], "output", p["unit"], p["description"], 0.0, depends_on=tuple(p.get("depends_on", ())))
            for p in c["outputs"]]
    return out


def params_vars(described, prefix=""):
    """Parameter Vars from ``models.params.describe`` metadata; a rule becomes the variable's declared min, so
    that an importer checks it before the run."""
    out = []
    for name, meta in described.items():
        desc = meta["description"]
        low = RULE_MIN.get(meta["rule"])
        out.append(Var(prefix + name, "parameter", meta["unit"], desc, float(meta["default"]), min=low))
    return out


@dataclass(frozen=True)
class BlockDeclaration:
    description: str
    variables: list


COLUMN_INITIAL = [
    Var("theta_sw_0", "parameter", "rad", "Initial steering-wheel angle", 0.0),
    Var("theta_s_0", "parameter", "rad", "Initial column angle", 0.0),
    Var("omega_sw_0", "parameter", "rad/s", "Initial steering-wheel speed", 0.0),
    Var("omega_s_0", "parameter", "rad/s", "Initial column speed", 0.0),
]


@lru_cache(maxsize=None)
def ecu_default():
    """The paper design: the ECU's default gains (``ECU_DEFAULT``)."""
    return control.design_ecu(ColumnParams())


def __getattr__(name):
    if name == "ECU_DEFAULT":
        return ecu_default()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_PER_OMEGA = ("1/s", "1/s", "1", "N.m/rad", "N.m/rad")           # d(state)/dt per rad/s of omega_s
_PER_TORQUE = ("rad/(N.m.s2)", "rad/(N.m.s2)", "rad/(N.m.s)", "1/s", "1/s")  # per N.m of tau_torsion
# decoupled state [omega_v, omega_s, torsion, tau_v, tau_v', tau_a, tau_a']
_PER_OMEGA_D = ("1/s", "1/s", "1", "N.m/rad", "N.m/(rad.s)", "N.m/rad", "N.m/(rad.s)")
_PER_TORQUE_D = ("rad/(N.m.s2)", "rad/(N.m.s2)", "rad/(N.m.s)", "1/s", "1/s2", "1/s", "1/s2")


def observer_gain_vars(symbol, observer, gain, units):
    """symbol[i,j], the gain of an observer on the outputs (omega_s, tau_torsion), as parameters; units: the
    per-state units of each output's column."""
    return [Var(f"{symbol}[{i + 1},{j + 1}]", "parameter", units[j][i],
                f"{observer} observer gain, state {i + 1}, output {j + 1} (omega_s, tau_torsion)", float(gain[i, j]))
            for i in range(len(units[0])) for j in range(2)]


def ecu_gain_vars(d):
    """K, L and Le (continuous-time) as parameters, with the units of d(state)/dt per measured output."""
    out = [Var(f"K[{i + 1}]", "parameter", unit, f"LQR gain on {x} (u = -K x)", float(d.K[i]))
           for i, (x, unit) in enumerate((("omega_sw", "N.m.s/rad"), ("omega_s", "N.m.s/rad"),
                                          ("torsion", "N.m/rad")))]
    out += [Var(f"L[{i + 1}]", "parameter", _PER_OMEGA[i], f"Known-input observer gain, row {i + 1} (y = omega_s)",
                float(d.L[i, 0])) for i in range(3)]
    return out + observer_gain_vars("Le", "Extended", d.Le, (_PER_OMEGA, _PER_TORQUE))


def ecu_design_vars(d):
    """The gains of the designs beyond the paper: decoupled observer Ld and driver-torque feedforward."""
    out = observer_gain_vars("Ld", "Decoupled", d.Ld, (_PER_OMEGA_D, _PER_TORQUE_D))
    out.append(Var("k_ff", "parameter", "1", "Driver-torque feedforward of mode assist_preserving "
                   "(u = -K x_hat - k_ff tau_v_hat)", float(d.k_ff)))
    return out


ECU_NOISE = [
    Var("noise_omega_s", "parameter", "rad/s", "Standard deviation of Gaussian noise added to every "
        "omega_s_meas sample the observers read (Co-Simulation; 0 = none)", 0.0, min=0.0),
    Var("noise_tau_torsion", "parameter", "N.m", "Standard deviation of Gaussian noise added to every "
        "tau_torsion_meas sample the observers read (Co-Simulation; 0 = none)", 0.0, min=0.0),
    Var("noise_seed", "parameter", "1", "Seed of the sensor noise (an integer; same seed, same samples)", 1.0),
]
ECU_SAMPLING = Var(
    "sampling", "parameter", "1", "When the inputs set before a step from t to t + h were sampled (Co-Simulation): "
    "start_of_step (at t, the FMI reading, any master: the observers run to t, the outputs are for t + h with one "
    "sample of computational delay on the command) or end_of_step (at t + h, as a Gauss-Seidel master gives them "
    "when the column steps first)", ecu.SAMPLING[0], enum=ecu.SAMPLING)


def _column():
    return BlockDeclaration(
        "EPS steering column, paper eqs. (1)-(2); exact step for inputs held over the step",
        contract_vars("SteeringColumn")
        + params_vars(describe(ColumnParams)) + COLUMN_INITIAL)


def _tire():
    return BlockDeclaration(
        "Modified LuGre tire/road torque about the steering axis (self-aligning + sticking), "
        "paper eqs. (9)-(23); exact exponential step for inputs held over the step",
        contract_vars("LuGreTire")
        + params_vars(describe(TireParams))
        + [Var("kappa_nu_mode", "parameter", "1",
               "kappa/nu of the lumped model: consistent (steady state of the distributed model) "
               "or paper (printed constants; unstable near straight-ahead without the guard)",
               "consistent", enum=KAPPA_NU_MODES)])


def _ecu():
    return BlockDeclaration(
        "EPS controller/observer: sampled LQR oscillation damping (default gains: the paper's q1=3, q2=12, "
        "r=1) on measured or estimated states, with a known-input, an extended and a decoupled torque observer",
        contract_vars("EpsEcu")
        + [Var("mode", "parameter", "1", "Control mode: " + "; ".join(
            f"{m} ({ecu.MODE_DESCRIPTIONS[m]})" for m in ecu.MODE_NAMES), "extended_observer",
            variability="tunable", enum=ecu.MODE_NAMES)]
        + ecu_gain_vars(ecu_default())
        + params_vars(describe(ColumnParams))
        + ecu_design_vars(ecu_default()) + ECU_NOISE + [ECU_SAMPLING])


class _BuiltOnFirstRead(Mapping):
    """{block: BlockDeclaration}, each built by its function when first read."""

    def __init__(self, builders):
        self._builders, self._built = builders, {}

    def __getitem__(self, block):
        if block not in self._built:
            self._built[block] = self._builders[block]()
        return self._built[block]

    def __iter__(self):
        return iter(self._builders)

    def __len__(self):
        return len(self._builders)


DECLARATIONS = _BuiltOnFirstRead({"SteeringColumn": _column, "LuGreTire": _tire, "EpsEcu": _ecu})

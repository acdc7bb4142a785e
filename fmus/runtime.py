"""Glue shared by the pythonfmu slaves: declared variables with units, input checks, full FMU state.

A block subclasses ``BlockSlave`` and implements:
- ``VARIABLES``: a list of ``Var`` (name, causality, unit, ...) from ``fmus.declarations``, the single
  declaration that the slave registration, ``build.py``'s modelDescription and the native build use;
- ``setup()``: build the models from the parameters (raise ValueError naming a bad one);
- ``advance(t, h)``: integrate over one communication step with the inputs held;
- ``compute_outputs()``: the outputs from the internal state and the current inputs;
- ``INTERNAL``: names of the attributes that hold internal state (saved with the FMU state).
"""
import math

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Integer, Real


CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
             "output": Fmi2Causality.output}
VARIABILITY = {"fixed": Fmi2Variability.fixed, "tunable": Fmi2Variability.tunable,
               "continuous": Fmi2Variability.continuous}


class BlockSlave(Fmi2Slave):
    """Base of every EPS slave; see the module docstring."""

    VARIABLES = []
    INTERNAL = ()
    author = "eps-cosim"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = self.DESCRIPTION
        self._vars_by_vr = {}
        self._outputs_dirty = True
        self._ready = False
        self._initializing = False
        self._errors = {}
        for v in self.VARIABLES:
            value = v.enum.index(v.start) + 1 if v.enum else v.start
            setattr(self, v.attr, value)
            kind = Integer if v.enum else Real
            kw = dict(causality=CAUSALITY[v.causality], variability=VARIABILITY[v.variability],
                      getter=self._getter(v), setter=self._setter(v))
            var = kind(v.name, **kw)
            self.register_variable(var, nested=False)
            self._vars_by_vr[var.value_reference] = v

    def _getter(self, v):
        attr = v.attr
        if v.causality == "output":
            def get():
                if self._outputs_dirty:
                    self._refresh()
                return getattr(self, attr)
            return get
        return lambda: getattr(self, attr)

    def _setter(self, v):
        attr = v.attr

        def set_(value):
            setattr(self, attr, value)
            self._outputs_dirty = True
        return set_

    # --- checks on every call -----------------------------------------------------
    # pythonfmu 0.7 turns a Python exception into fmi2Fatal, and its exception path leaves the host
    # process unstable (crashes in later calls or at exit). So no error raises: the call is refused,
    # the reason is logged with status error, and every doStep returns fmi2Discard until it is mended.
    def _fail(self, message, key="_general"):
        self.log(message, Fmi2Status.error)
        self._errors[key] = message

    def _refusal(self, v, value, kind):
        """Why setting v to value is refused, or None."""
        if v is None:
            return f"{self.modelName}: no {kind} variable with valueReference"
        if v.causality == "output":
            return f"{self.modelName}.{v.name}: an output cannot be set"
        if v.causality == "parameter" and v.variability == "fixed" and self._ready:
            return f"{self.modelName}.{v.name}: fixed parameter cannot change after initialization"
        if kind == "Real" and not math.isfinite(value):
            return f"{self.modelName}.{v.name} = {value}: must be finite"
        if kind == "Real" and v.min is not None and value < v.min:
            return f"{self.modelName}.{v.name} = {value}: must be " + ("> 0" if v.min == math.ulp(0.0) else f">= {v.min}")
        if kind == "Real" and v.max is not None and value > v.max:
            return f"{self.modelName}.{v.name} = {value}: must be <= {v.max}"
        if kind == "Integer" and not 1 <= value <= len(v.enum):
            return f"{self.modelName}.{v.name} = {value}: must be 1..{len(v.enum)} ({', '.join(v.enum)})"
        return None

    def _set(self, vrs, values, kind, setter):
        for vr, value in zip(vrs, values):
            v = self._vars_by_vr.get(vr)
            if v is not None and (kind == "Integer") != bool(v.enum):
                v = None
            why = self._refusal(v, value, kind)
            key = v.name if v is not None else f"vr {vr}"
            if why:
                self._fail(why if v is not None else f"{why} {vr}", key)
            else:
                self._errors.pop(key, None)
                setter([vr], [value])

    def set_real(self, vrs, values):
        self._set(vrs, values, "Real", super().set_real)

    def set_integer(self, vrs, values):
        self._set(vrs, values, "Integer", super().set_integer)

    def enum_value(self, name):
        """Item name of an Enumeration variable."""
        v = next(v for v in self.VARIABLES if v.name == name)
        return v.enum[int(getattr(self, v.attr)) - 1]

    # --- FMI life cycle -------------------------------------------------------------
    def enter_initialization_mode(self):
        self._initializing = True

    def exit_initialization_mode(self):
        self._initializing = False
        try:
            self.setup()
        except ValueError as e:
            self._fail(f"{self.modelName}: invalid parameter: {e}", "_parameters")
            return
        self._ready = True
        self._outputs_dirty = True

    def do_step(self, current_time, step_size):
        """One communication step; False (fmi2Discard) with a logged reason when it cannot be done."""
        if self._errors:
            self.log(f"{self.modelName}: step refused: " + "; ".join(self._errors.values()), Fmi2Status.error)
            return False
        if not self._ready:
            self.log(f"{self.modelName}: doStep before initialization", Fmi2Status.error)
            return False
        if not (step_size > 0 and math.isfinite(step_size)):
            self.log(f"{self.modelName}: communication step {step_size}: must be > 0", Fmi2Status.error)
            return False
        previous = {name: getattr(self, name) for name in self.INTERNAL}
        self.advance(current_time, step_size)
        self._outputs_dirty = True
        for name in self.INTERNAL:
            if not np.all(np.isfinite(getattr(self, name))):
                for n, value in previous.items():
                    setattr(self, n, value)
                self._fail(f"{self.modelName}: internal state {name} became non-finite at t = "
                           f"{current_time + step_size}; the step is discarded", "_state")
                return False
        return True

    def _refresh(self):
        if not self._ready and self._initializing:
            try:  # in initialization mode the outputs follow the parameters and inputs set so far
                self.setup()
            except ValueError:
                return  # reported by exitInitializationMode
        if self._ready or self._initializing:
            for name, value in self.compute_outputs().items():
                setattr(self, name, float(value))
        self._outputs_dirty = False

    # --- full FMU state -------------------------------------------------------------
    def _get_fmu_state(self):
        state = {v.attr: getattr(self, v.attr) for v in self.VARIABLES if v.causality != "output"}
        for name in self.INTERNAL + ("_ready", "_errors"):
            value = getattr(self, name, None)
            state[name] = value.tolist() if isinstance(value, np.ndarray) else value
        return state

    def _set_fmu_state(self, state):
        for name, value in state.items():
            setattr(self, name, np.array(value) if isinstance(value, list) else value)
        self._errors = dict(self._errors)
        if self._ready:
            self.setup(keep_state=True)
        self._outputs_dirty = True

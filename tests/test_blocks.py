"""One descriptor per block (fmus.blocks): every consumer reads it, and the ECU's gain names are written once
(models.ecu.GAINS)."""
import numpy as np
import pytest

import fmus
from fmus import blocks, distribution, make_cases
from fmus.declarations import DECLARATIONS, ECU_DEFAULT
from fmus.native import build_native
from models import control, ecu
from models.column import ColumnParams


def test_every_consumer_lists_the_descriptors_blocks():
    names = list(blocks.BLOCKS)
    assert names == ["SteeringColumn", "LuGreTire", "EpsEcu"]
    assert list(fmus.BLOCKS) == names and list(DECLARATIONS) == names
    assert list(make_cases.BLOCKS) == names and list(build_native.NATIVE) == names
    assert fmus.BLOCKS["EpsEcu"] == ("fmus.eps_ecu", "EpsEcu") == blocks.BLOCKS["EpsEcu"].slave
    assert fmus.AUXILIARY == {"DriverArm": ("fmus.driver_arm", "DriverArm")}
    assert build_native.NATIVE["EpsEcu"] is blocks.BLOCKS["EpsEcu"].native()
    implementations = distribution.blocks()["implementations"]
    assert implementations == {"EpsEcu": {"design_hook": "models.ecu:design_parameters", "design_selector": "mode",
                                          "sampling_parameter": "sampling"}}


def test_the_ecu_declares_exactly_the_gains_of_models_ecu_with_the_default_design():
    declared = {v.name: v for v in DECLARATIONS["EpsEcu"].variables}
    names = ecu.gain_names()
    assert len(names) == 3 + 3 + 10 + 14 + 1
    assert [n for n in declared if n in set(names)] == names          # declared in GAINS order
    values = ecu.gain_values(ECU_DEFAULT)
    assert all(declared[n].causality == "parameter" and declared[n].start == values[n] for n in names)
    assert declared["Le[5,2]"].unit == "1/s" and declared["K[3]"].unit == "N.m/rad"
    assert all(declared[n].unit and declared[n].description for n in names)


def test_design_hook_names_are_the_declared_parameters():
    declared = {v.name for v in DECLARATIONS["EpsEcu"].variables if v.causality == "parameter"}
    hook = ecu.design_parameters(q1=5.0, Jv=0.05)
    assert set(hook) <= declared and set(ecu.gain_names()) <= set(hook)


@pytest.mark.parametrize("q1", [3.0, 7.5])
def test_gains_round_trip_through_their_parameter_names(q1):
    d = control.design_ecu(ColumnParams(), q1=q1)
    back = ecu.design_from_gains(ecu.gain_values(d))
    for symbol in ecu.GAINS:
        original, restored = np.asarray(getattr(d, symbol)), np.asarray(getattr(back, symbol))
        assert restored.shape == original.shape == ecu.GAINS[symbol]
        assert np.array_equal(restored, original), symbol
    with pytest.raises(KeyError, match="Ld"):
        ecu.design_from_gains({k: v for k, v in ecu.gain_values(d).items() if not k.startswith("Ld[3")})


def test_reading_the_descriptors_imports_neither_models_nor_scipy():
    # cosim's registry reads fmus.distribution.blocks() at every run, also on a design-memo hit
    import subprocess
    import sys
    from pathlib import Path
    code = ("import sys, fmus, fmus.blocks, fmus.distribution\n"
            "table = fmus.distribution.blocks()\n"
            "assert table['implementations']['EpsEcu']['design_hook'] == 'models.ecu:design_parameters'\n"
            "assert list(fmus.BLOCKS) == ['SteeringColumn', 'LuGreTire', 'EpsEcu']\n"
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'models', 'scipy', 'numpy'}))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).resolve().parents[1], check=True,
                         capture_output=True, text=True).stdout.strip()
    assert out == "[]"

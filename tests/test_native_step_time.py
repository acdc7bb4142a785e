"""Native doStep refuses a communication point other than the FMU's current time, and a step past a defined stop
time, naming both times in the log (FMI 2.0 and 3.0)."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "native"))
import native_support as ns  # noqa: E402


def _started(version, stop=None):
    fmu = ns.Fmu(ns.native_fmus()[("SteeringColumn", version)])
    if version == 2:
        fmu.fmu.setupExperiment(startTime=0.0, stopTime=stop)
        fmu.fmu.enterInitializationMode()
    else:
        fmu.fmu.enterInitializationMode(startTime=0.0, stopTime=stop)
    fmu.fmu.exitInitializationMode()
    return fmu


def _refused(fmu, t, h):
    with pytest.raises(Exception):
        fmu.step(t, h)
    fmu.fmu.freeInstance()
    return fmu.messages[-1]


@pytest.mark.parametrize("version", ns.VERSIONS)
@pytest.mark.parametrize("t, shown", [(-5.0, "-5"), (100.0, "100"), (0.0010001, "0.0010001")])
def test_do_step_at_another_time_is_refused(version, t, shown):
    fmu = _started(version)
    fmu.step(0.0, 0.001)
    message = _refused(fmu, t, 0.001)
    assert message == (f"fmi{version}DoStep: currentCommunicationPoint = {shown} is not the FMU's current time "
                       f"0.001"), message


@pytest.mark.parametrize("version", ns.VERSIONS)
def test_rounding_of_the_importers_time_is_accepted(version):
    fmu = _started(version, stop=1.0)
    h = 0.1
    for n in range(10):   # t = n h differs from the FMU's accumulated t + h by a few ulp
        fmu.step(n * h, h)
    fmu.free()


@pytest.mark.parametrize("version", ns.VERSIONS)
def test_a_step_past_the_stop_time_is_refused(version):
    fmu = _started(version, stop=0.0015)
    fmu.step(0.0, 0.001)
    message = _refused(fmu, 0.001, 0.001)
    assert message == (f"fmi{version}DoStep: the step from 0.001 by 0.001 ends past the stop time 0.0015 of the "
                       f"experiment"), message

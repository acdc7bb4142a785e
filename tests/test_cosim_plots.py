"""Run plots take their axis units from the model descriptions."""
import cosim
from cosim.results import axis_label


def test_recorded_units_come_from_the_model_description(tmp_path):
    r = cosim.run("cosim/scenarios/open_loop_release.yaml", overrides={"run.stop": 0.1})
    assert r.ok, r.error
    assert r.units["column.omega_sw"] == "rad/s"
    assert r.units["column.tau_driver"] == "N.m"     # a recorded input: the input's unit
    assert r.units["column.alpha_sw"] == "rad/s2"
    cosim.write_results(r, tmp_path)
    assert (tmp_path / "column.png").is_file()


def test_axis_label():
    assert axis_label("omega_sw", "rad/s") == "omega_sw [rad/s]"
    assert axis_label("mode", "1") == "mode [-]"
    assert axis_label("y", None) == "y [unit not declared]"

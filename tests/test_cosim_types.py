"""Every FMI 2 and FMI 3 type end to end and exact: start values, signals, connections, events, results.csv.

The fixture (tests/fixtures/cosim_fixture_types.c) copies each input to the output of its type. fmpy runs the
same FMU with the same start values; every numeric column agrees exactly (fmpy records no String or Binary,
which are checked against the values set)."""
import csv
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import types_fixture  # noqa: E402

import cosim  # noqa: E402

INT_TYPES = ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
EXTREMES = {"Int8": -128, "UInt8": 255, "Int16": -32768, "UInt16": 65535, "Int32": -2 ** 31, "UInt32": 2 ** 32 - 1,
            "Int64": -2 ** 63, "UInt64": 2 ** 64 - 1}


@pytest.fixture(scope="module")
def fmu3():
    path = types_fixture(3)
    if path is None:
        pytest.skip("no C compiler for the fixture")
    return path


@pytest.fixture(scope="module")
def fmu2():
    path = types_fixture(2)
    if path is None:
        pytest.skip("no C compiler for the fixture")
    return path


def one(fmu, start=None, **run):
    return {"components": {"m": {"fmu": str(fmu), "start": start or {}}},
            "run": dict({"stop": 1.0, "step": 0.1}, **run)}


def test_every_fmi3_type_start_values_match_fmpy_exactly(fmu3):
    import fmpy
    start = {f"{t}_input": x for t, x in EXTREMES.items()}
    start.update({"Float32_continuous_input": 0.3, "Float32_discrete_input": -1.5e-38, "Float64_continuous_input": 0.1,
                  "Float64_discrete_input": -2.5, "Boolean_input": True, "Enumeration_input": "third",
                  "String_input": "h\u00e9llo, \"world\"", "Binary_input": "0x00ff10"})
    r = cosim.run(one(fmu3, start))
    assert r.status == "ok", r.error
    fm = dict(start, Enumeration_input=3, Binary_input="00ff10")   # fmpy takes Binary as hex text
    ref = fmpy.simulate_fmu(str(fmu3), start_values=fm, stop_time=1.0, output_interval=0.1)
    assert len(ref) == len(r.time) == 11
    for name in ref.dtype.names[1:]:
        ours = r.values(f"m.{name}")
        if name == "integral":   # fmpy steps (n + 1) h - n h, cosim h: they agree to rounding
            np.testing.assert_allclose(ours, ref[name], rtol=1e-14, atol=0)
            continue
        assert np.array_equal(np.asarray(ours, dtype=ref[name].dtype), ref[name]), name
        assert np.array_equal(ours, ref[name].astype(ours.dtype)), name   # and ours were exact to begin with
    assert r.values("m.UInt64_output").dtype == np.uint64 and r.values("m.UInt64_output")[-1] == 2 ** 64 - 1
    assert r.values("m.Int64_output").dtype == np.int64 and r.values("m.Int64_output")[-1] == -2 ** 63
    assert np.float32(r.values("m.Float32_continuous_output")[0]) == np.float32(0.3)
    assert list(r.values("m.String_output")) == ["h\u00e9llo, \"world\""] * 11
    assert list(r.values("m.Binary_output")) == [b"\x00\xff\x10"] * 11


def test_every_fmi2_type_start_values_match_fmpy_exactly(fmu2):
    import fmpy
    start = {"Float64_continuous_input": 0.1, "Float64_discrete_input": -2.5, "Int32_input": -2 ** 31,
             "Boolean_input": True, "Enumeration_input": "second", "String_input": "zwei"}
    r = cosim.run(one(fmu2, start))
    assert r.status == "ok", r.error
    ref = fmpy.simulate_fmu(str(fmu2), start_values=dict(start, Enumeration_input=2), stop_time=1.0,
                            output_interval=0.1)
    for name in ref.dtype.names[1:]:
        if name == "integral":   # fmpy steps (n + 1) h - n h, cosim h: they agree to rounding
            np.testing.assert_allclose(r.values(f"m.{name}"), ref[name], rtol=1e-14, atol=0)
            continue
        assert np.array_equal(np.asarray(r.values(f"m.{name}"), dtype=ref[name].dtype), ref[name]), name
    assert list(r.values("m.String_output")) == ["zwei"] * 11


def test_a_float32_input_gets_float32_of_its_signal_not_an_integer(fmu3):
    data = one(fmu3)
    data["inputs"] = [{"to": "m.Float32_continuous_input", "type": "ramp", "height": 1.0, "duration": 1.0},
                      {"to": "m.Float32_discrete_input", "type": "constant", "value": 0.3}]
    r = cosim.run(data)
    assert r.status == "ok", r.error
    held = np.clip(np.maximum(r.time - 0.1, 0.0), 0, 1)   # the output after a step is the input set before it
    assert np.array_equal(r.values("m.Float32_continuous_output"), held.astype(np.float32).astype(float))
    assert np.array_equal(r.values("m.Float32_continuous_input"), r.time)   # recorded: the signal's value
    assert np.all(r.values("m.Float32_discrete_output") == float(np.float32(0.3)))


def test_64_bit_integers_stay_exact_through_a_connection_and_in_results_csv(fmu3, tmp_path):
    data = {"components": {"a": {"fmu": str(fmu3), "start": {"UInt64_input": 2 ** 64 - 1, "Int64_input": -2 ** 63}},
                           "b": {"fmu": str(fmu3), "start": {"UInt64_input": 2 ** 53 + 1}}},
            "connections": [{"from": "a.UInt64_output", "to": "b.UInt64_input"},
                            {"from": "a.Int64_output", "to": "b.Int64_input"}],
            "events": [{"time": 0.5, "set": "a.UInt64_input", "value": 2 ** 53 + 1}],
            "run": {"stop": 1.0, "step": 0.1, "outputs": ["b.UInt64_output", "b.Int64_output", "a.UInt64_input"]}}
    r = cosim.run(data)
    assert r.status == "ok", r.error
    u = r.values("b.UInt64_output")
    assert [int(x) for x in u] == [2 ** 64 - 1] * 6 + [2 ** 53 + 1] * 5   # a steps before b (Gauss-Seidel)
    assert [int(x) for x in r.values("b.Int64_output")] == [-2 ** 63] * 11
    cosim.write_results(r, tmp_path / "out", plots=False)
    rows = list(csv.reader(open(tmp_path / "out" / "results.csv", encoding="utf-8")))
    assert rows[0] == ["time", "b.UInt64_output", "b.Int64_output", "a.UInt64_input"]
    assert rows[1][1:] == ["18446744073709551615", "-9223372036854775808", "18446744073709551615"]
    assert rows[-1][1:] == [str(2 ** 53 + 1), "-9223372036854775808", str(2 ** 53 + 1)]


def test_a_uint64_start_of_2_pow_53_plus_1_comes_back_exact(fmu3):
    r = cosim.run(one(fmu3, {"UInt64_input": 2 ** 53 + 1, "Int64_input": 2 ** 62 + 3}))
    assert int(r.values("m.UInt64_output")[0]) == 2 ** 53 + 1
    assert int(r.values("m.Int64_output")[-1]) == 2 ** 62 + 3


def test_string_and_binary_connected_between_two_fmus_and_recorded(fmu3, tmp_path):
    data = {"components": {"a": {"fmu": str(fmu3), "start": {"String_input": "first", "Binary_input": "0x0102"}},
                           "b": {"fmu": str(fmu3)}},
            "connections": [{"from": "a.String_output", "to": "b.String_input"},
                            {"from": "a.Binary_output", "to": "b.Binary_input"}],
            "events": [{"time": 0.3, "set": "a.Binary_input", "value": "0x"},
                       {"time": 0.5, "set": "a.String_input", "value": "a \"quoted\", line"}],
            "run": {"stop": 1.0, "step": 0.1,
                    "outputs": ["b.String_output", "b.Binary_output", "a.String_input", "b.Binary_input"]}}
    r = cosim.run(data)
    assert r.status == "ok", r.error
    assert list(r.values("b.String_output")) == ["first"] * 6 + ["a \"quoted\", line"] * 5
    assert list(r.values("b.Binary_output")) == [b"\x01\x02"] * 4 + [b""] * 7
    assert list(r.values("a.String_input")) == ["first"] * 5 + ["a \"quoted\", line"] * 6   # the event at 0.5
    cosim.write_results(r, tmp_path / "out", plots=False)
    text = (tmp_path / "out" / "results.csv").read_text(encoding="utf-8")
    assert text.splitlines()[1] == '0.0,"first",0x0102,"first",0x0102'
    assert text.splitlines()[-1] == '1.0,"a ""quoted"", line",0x,"a ""quoted"", line",0x'
    rows = list(csv.reader(text.splitlines()))
    assert rows[-1][1] == "a \"quoted\", line"


def test_fmi2_integer_boolean_string_enumeration_connected(fmu2):
    data = {"components": {"a": {"fmu": str(fmu2), "start": {"Int32_input": 2 ** 31 - 1, "Boolean_input": True,
                                                             "String_input": "s", "Enumeration_input": "third"}},
                           "b": {"fmu": str(fmu2)}},
            "connections": [{"from": f"a.{t}_output", "to": f"b.{t}_input"}
                            for t in ("Int32", "Boolean", "String", "Enumeration")],
            "run": {"stop": 0.2, "step": 0.1}}
    r = cosim.run(data)
    assert r.status == "ok", r.error
    assert list(r.values("b.Int32_output")) == [2 ** 31 - 1] * 3
    assert list(r.values("b.Boolean_output")) == [1] * 3
    assert list(r.values("b.String_output")) == ["s"] * 3
    assert list(r.values("b.Enumeration_output")) == [3] * 3


def test_fmi2_enumeration_into_fmi3_enumeration_and_integer_widening(fmu2, fmu3):
    data = {"components": {"a": {"fmu": str(fmu2), "start": {"Enumeration_input": 2, "Int32_input": -7}},
                           "b": {"fmu": str(fmu3)}},
            "connections": [{"from": "a.Enumeration_output", "to": "b.Enumeration_input"},
                            {"from": "a.Int32_output", "to": "b.Int64_input"}],
            "run": {"stop": 0.2, "step": 0.1, "outputs": ["b.Enumeration_output", "b.Int64_output"]}}
    r = cosim.run(data)
    assert r.status == "ok", r.error
    assert list(r.values("b.Enumeration_output")) == [2] * 3
    assert list(r.values("b.Int64_output")) == [-7] * 3


def connection(fmu3, source, target, **extra):
    return {"components": {"a": {"fmu": str(fmu3)}, "b": {"fmu": str(fmu3)}},
            "connections": [dict({"from": f"a.{source}", "to": f"b.{target}"}, **extra)],
            "run": {"stop": 0.2, "step": 0.1}}


@pytest.mark.parametrize("source, target", [("Float64_continuous_output", "Float32_continuous_input"),
                                            ("Int64_output", "Int8_input"), ("UInt64_output", "Int64_input"),
                                            ("Int8_output", "UInt8_input"), ("Int32_output", "Float64_continuous_input"),
                                            ("Boolean_output", "Int8_input")])
def test_a_connection_that_could_lose_values_needs_convert_true(fmu3, source, target):
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(connection(fmu3, source, target)))
    assert str(e.value).startswith("connections[0]: type mismatch: ")
    assert "add convert: true to the connection" in str(e.value)
    assert cosim.validate(cosim.from_dict(connection(fmu3, source, target, convert=True)))


@pytest.mark.parametrize("source, target", [("Int8_output", "Int16_input"), ("UInt8_output", "Int16_input"),
                                            ("UInt32_output", "UInt64_input"), ("Int32_output", "Int64_input"),
                                            ("Float32_continuous_output", "Float64_continuous_input")])
def test_widening_connections_are_implicit_and_exact(fmu3, source, target):
    data = connection(fmu3, source, target)
    value = {"Int8": -128, "UInt8": 255, "UInt32": 2 ** 32 - 1, "Int32": -2 ** 31, "Float32": 0.1}[source.split("_")[0]]
    data["components"]["a"]["start"] = {source.replace("output", "input"): value}
    r = cosim.run(data)
    assert r.status == "ok", r.error
    out = target.replace("input", "output")
    expected = float(np.float32(value)) if source.startswith("Float32") else value
    assert list(r.values(f"b.{out}")) == [expected] * 3


def test_converted_values_are_rounded_and_out_of_range_stops_the_run(fmu3):
    data = connection(fmu3, "Float64_continuous_output", "Float32_continuous_input", convert=True)
    data["inputs"] = [{"to": "a.Float64_continuous_input", "type": "constant", "value": 0.1}]
    r = cosim.run(data)
    assert list(r.values("b.Float32_continuous_output")) == [float(np.float32(0.1))] * 3
    data = connection(fmu3, "Int64_output", "Int8_input", convert=True)
    data["events"] = [{"time": 0.1, "set": "a.Int64_input", "value": 128}]
    r = cosim.run(data)
    assert r.status == "failed"
    assert r.error == ("b: fmi3SetInt8: input value reference 9 at t = 0.1: 128 is outside the range of Int8 "
                       "(-128 .. 127); the run stops rather than wrap or clip it")
    assert len(r.time) == 2   # the rows up to the failure are kept


def test_a_signal_outside_an_integer_input_range_stops_the_run(fmu3):
    data = one(fmu3)
    data["inputs"] = [{"to": "m.UInt8_input", "type": "ramp", "height": 300.0, "duration": 1.0}]
    r = cosim.run(data)
    assert r.status == "failed"
    assert r.error == ("m: fmi3SetUInt8: input value reference 11 at t = 0.9: 270 is outside the range of UInt8 "
                       "(0 .. 255); the run stops rather than wrap or clip it")
    assert list(r.values("m.UInt8_output")) == [0, 0, 30, 60, 90, 120, 150, 180, 210, 240]   # rows to t = 0.9


def test_scenario_values_are_range_checked_and_binary_is_hex(fmu3):
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(one(fmu3, {"Int8_input": 128})))
    assert str(e.value) == ("components.m.start.Int8_input: 128 is outside the range of Int8 (-128 .. 127) "
                            "for Int8 variable 'Int8_input'")
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(one(fmu3, {"Binary_input": "0xabc"})))
    assert str(e.value) == ("components.m.start.Binary_input: '0xabc' is not hex digits (write Binary values like "
                            "\"0x48656c6c6f\") for Binary variable 'Binary_input'")
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(dict(one(fmu3), inputs=[{"to": "m.String_input", "type": "constant",
                                                                "value": 1}])))
    assert str(e.value).startswith("inputs[0].to: signals cannot drive String inputs")


def test_the_kernel_runs_float64_only_plans_and_says_why_not_others(fmu3):
    from cosim.kernel import library, path
    if library() is None:
        pytest.skip("kernel not built")
    data = one(fmu3, run=None)
    data["run"] = {"stop": 1.0, "step": 0.1, "outputs": ["m.Float64_continuous_output", "m.integral"]}
    data["inputs"] = [{"to": "m.Float64_continuous_input", "type": "constant", "value": 2.0}]
    assert path(cosim.validate(cosim.from_dict(data)))[0] == "kernel"
    data["run"]["outputs"].append("m.UInt64_output")
    assert path(cosim.validate(cosim.from_dict(data))) == (
        "python", "'m.UInt64_output' is exchanged as UInt64; the kernel exchanges Real/Float64 only")


def test_isolation_refuses_binary_exchange(fmu3):
    """An isolated component's worker forwards values; Binary variables pass pointers: refused in one line."""
    data = {"components": {"a": {"fmu": str(fmu3), "isolate": True, "start": {"Binary_input": "0x0102"}}},
            "run": {"stop": 1.0, "step": 0.1, "outputs": ["a.Binary_output"]}}
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(data))
    assert str(e.value).startswith("components.a.isolate: an isolated component's worker forwards values, not the "
                                   "pointers of Binary variables (Binary_input)")
    data["components"]["a"].pop("start")
    data["run"]["outputs"] = ["a.String_output"]   # the FMU has Binary variables; unused, they need no pointers
    assert cosim.validate(cosim.from_dict(data)).components["a"].isolate

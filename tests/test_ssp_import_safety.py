"""SSP import of untrusted archives: only what the SSD references is read, never anything outside the archive,
limits refused by name, every malformed archive a one-line error (exit 1 or 2, no traceback), and nothing left
in the temporary folder. The last test generates archives (valid and mutated) with hypothesis.
"""
import contextlib
import io
import os
import stat
import sys
import tempfile
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from lxml import etree

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import REPO  # noqa: E402

import cosim.apps.cli  # noqa: E402
from cosim import loaded  # noqa: E402
from cosim.apps import ssp_import  # noqa: E402
from cosim.apps.ssp_import import load_ssp  # noqa: E402

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="{ssc}" xmlns:ssd="{ssd}" xmlns:ssv="{ssv}" version="1.0" name="wheel">
  <ssd:System name="wheel">
    <ssd:Elements>
      <ssd:Component name="column" type="application/x-fmu-sharedlibrary" source="resources/SteeringColumn.fmu">
        <ssd:Connectors>
          <ssd:Connector name="tau_load" kind="input"><ssc:Real unit="N.m"/></ssd:Connector>
          <ssd:Connector name="delta" kind="output"><ssc:Real unit="rad"/></ssd:Connector>
          <ssd:Connector name="delta_dot" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings><ssd:ParameterBinding source="resources/column.ssv"/></ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="tire" type="application/x-fmu-sharedlibrary" source="resources/LuGreTire.fmu">
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="tire">
                <ssv:Parameters><ssv:Parameter name="v"><ssv:Real value="2.0"/></ssv:Parameter></ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="column" startConnector="delta" endElement="tire" endConnector="delta">
        <ssc:LinearTransformation factor="1.0" offset="0.0"/>
      </ssd:Connection>
      <ssd:Connection startElement="column" startConnector="delta_dot" endElement="tire" endConnector="delta_dot"/>
      <ssd:Connection startElement="tire" startConnector="tau_load" endElement="column" endConnector="tau_load"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="0.05"/>
</ssd:SystemStructureDescription>
""".format(**NS)
SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="{ssv}" version="1.0" name="column">
  <ssv:Parameters><ssv:Parameter name="theta_sw_0"><ssv:Real value="0.1"/></ssv:Parameter></ssv:Parameters>
</ssv:ParameterSet>
""".format(**NS)
BOMB = ('<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol">'
        + "".join(f'<!ENTITY lol{i} "{("&lol" + (str(i - 1) if i > 1 else "") + ";") * 10}">' for i in range(1, 10))
        + ']>\n<ssv:ParameterSet xmlns:ssv="{ssv}" version="1.0" name="x"><ssv:Parameters><ssv:Parameter name="v">'
          '<ssv:String value="&lol9;"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>'.format(**NS))
XXE = ('<?xml version="1.0"?>\n<!DOCTYPE p [<!ENTITY host SYSTEM "file:///etc/hostname">]>\n'
       '<ssv:ParameterSet xmlns:ssv="{ssv}" version="1.0" name="x"><ssv:Parameters><ssv:Parameter name="v">'
       '<ssv:String value="&host;"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>'.format(**NS))


class Files(dict):
    def __repr__(self):   # hypothesis prints the arguments of a failing example: not megabytes of FMU
        return f"<FMU bytes of {', '.join(self)}>"


@pytest.fixture(scope="module")
def fmus(fmu_dir):
    return Files({b: (fmu_dir / "native" / "fmi2" / f"{b}.fmu").read_bytes() for b in ("SteeringColumn", "LuGreTire")})


@pytest.fixture(scope="module")
def bait(tmp_path_factory, fmus):
    """Files outside every archive that a hostile SSD points at: an FMU and a parameter set with v = 27.5."""
    folder = tmp_path_factory.mktemp("bait")
    (folder / "bait.fmu").write_bytes(fmus["LuGreTire"])
    (folder / "bait.ssv").write_text(SSV.replace('"theta_sw_0"', '"v"').replace('"0.1"', '"27.5"'))
    return folder


OPENED = []   # paths opened while the audit hook records (sys.addaudithook cannot be removed: one per process)
_HOOK = []


def _watch_opens():
    if not _HOOK:
        def hook(event, args):
            if event == "open" and args and isinstance(args[0], (str, bytes, os.PathLike)):
                OPENED.append(os.fsdecode(args[0]))
        sys.addaudithook(hook)
        _HOOK.append(hook)


def entries(fmus, ssd=SSD, ssv=SSV):
    return [["SystemStructure.ssd", ssd.encode(), {}], ["resources/column.ssv", ssv.encode(), {}],
            ["resources/SteeringColumn.fmu", fmus["SteeringColumn"], {}],
            ["resources/LuGreTire.fmu", fmus["LuGreTire"], {}]]


def write_archive(path, items):
    """Write [name, bytes, options] entries; options may set crc/encrypted/method (patched into the central
    directory, which is what zipfile trusts) or symlink (the entry's mode)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data, options in items:
            info = zipfile.ZipInfo(name, (2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = ((stat.S_IFLNK | 0o777) if options.get("symlink") else 0o644) << 16
            zf.writestr(info, data)
            if options.get("crc"):
                zf.filelist[-1].CRC ^= 0x5A5A
            if options.get("encrypted"):
                zf.filelist[-1].flag_bits |= 0x1
            if options.get("method"):
                zf.filelist[-1].compress_type = 99
    return path


def cli(*argv):
    """(exit code, stderr) of python -m cosim ARGV in this process: any exception other than the CLI's own
    handling escapes and fails the test (that is a traceback)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cosim.apps.cli.main([str(a) for a in argv])
    return code, err.getvalue()


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def test_valid_archive_imports_unpacking_only_the_referenced_fmus(fmus, tmp_path, private_tmp):
    items = entries(fmus) + [["resources/big.bin", b"\0" * (64 * 1024 ** 2), {}],   # compresses 1000:1
                             ["docs/readme.txt", b"not referenced", {}]]
    path = write_archive(tmp_path / "a.ssp", items)
    scenario = load_ssp(path)
    unpacked = sorted(p.relative_to(scenario.base_dir).as_posix() for p in scenario.base_dir.rglob("*") if p.is_file())
    assert unpacked == ["0/SteeringColumn.fmu", "1/LuGreTire.fmu"]
    assert scenario.data["components"]["column"]["parameters"] == {"theta_sw_0": 0.1}
    assert scenario.data["components"]["tire"]["start"] == {"v": 2.0}
    ssp_import.remove_unpacked()
    assert list(private_tmp.iterdir()) == []
    code, err = cli("run", path, "--out", tmp_path / "out", "--no-plots", "--quiet")
    assert (code, err) == (0, "")
    loaded.remove_extracted()
    assert list(private_tmp.iterdir()) == []     # run removed its unpacked folder


def test_the_command_line_leaves_nothing_behind_also_on_errors_and_ctrl_c(fmu_dir, fmus, tmp_path):
    import signal
    import subprocess
    import time
    good = write_archive(tmp_path / "good.ssp", entries(fmus))
    bad = write_archive(tmp_path / "bad.ssp", entries(fmus, ssv="not xml"))
    env = dict(os.environ, TMPDIR=str(tmp_path / "tmp"), PYTHONPATH=str(REPO))
    (tmp_path / "tmp").mkdir()
    for archive, command, code in ((good, "validate", 0), (good, "run", 0), (bad, "run", 2), (bad, "validate", 2)):
        more = ["--out", tmp_path / "o", "--no-plots", "--quiet"] if command == "run" else []
        r = subprocess.run([sys.executable, "-m", "cosim", command, archive, *more], env=env, capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == code, r.stderr
        assert list((tmp_path / "tmp").iterdir()) == [], (command, archive)
    p = subprocess.Popen([sys.executable, "-m", "cosim", "run", good, "--out", tmp_path / "o", "--no-plots",
                          "--quiet", "--set", "run.stop=100", "--set", "run.real_time=1"], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "interrupted" in err, err     # in the loop or (a loaded machine) before it
    assert list((tmp_path / "tmp").iterdir()) == []


def _ssd(**edits):
    root = etree.fromstring(SSD.encode())
    for xpath, (attribute, value) in edits.items():
        root.xpath(xpath, namespaces=NS)[0].set(attribute, value)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8").decode()


COLUMN = "//ssd:Component[@name='column']"
BINDING = COLUMN + "/ssd:ParameterBindings/ssd:ParameterBinding"
REFUSED = {   # name -> (entries edit, expected start of the error)
    "absolute FMU source": (lambda e, b: _set(e, 0, _ssd(**{COLUMN: ("source", str(b / "bait.fmu"))})),
                            "error: Component 'column'.source: source '/"),
    "FMU source up and out": (lambda e, b: _set(e, 0, _ssd(**{COLUMN: ("source", "resources/../../bait/bait.fmu")})),
                              "error: Component 'column'.source: source 'resources/../../bait/bait.fmu' points "
                              "outside the archive"),
    "file URI": (lambda e, b: _set(e, 0, _ssd(**{COLUMN: ("source", f"file://{b / 'bait.fmu'}")})),
                 "error: Component 'column'.source: source 'file://"),
    "escaped dots": (lambda e, b: _set(e, 0, _ssd(**{COLUMN: ("source", "%2e%2e/bait/bait.fmu")})),
                     "error: Component 'column'.source: source '%2e%2e/bait/bait.fmu' points outside the archive"),
    "absolute .ssv source": (lambda e, b: _set(e, 0, _ssd(**{BINDING: ("source", str(b / "bait.ssv"))})),
                             "error: Component 'column' ParameterBinding.source: source '/"),
    ".ssv up and out": (lambda e, b: _set(e, 0, _ssd(**{BINDING: ("source", "../bait/bait.ssv")})),
                        "error: Component 'column' ParameterBinding.source: source '../bait/bait.ssv' points outside"),
    "symlink entry": (lambda e, b: e[2][2].update(symlink=True),
                      "error: Component 'column'.source: 'resources/SteeringColumn.fmu' is a symbolic link"),
    "ssv not XML": (lambda e, b: _set(e, 1, "this is not XML"), "error: resources/column.ssv: invalid XML"),
    "ssv entity bomb": (lambda e, b: _set(e, 1, BOMB), "error: resources/column.ssv: has a DOCTYPE declaration"),
    "ssv XXE": (lambda e, b: _set(e, 1, XXE), "error: resources/column.ssv: has a DOCTYPE declaration"),
    "ssv root element": (lambda e, b: _set(e, 1, SSV.replace("ssv:ParameterSet", "ssv:ParameterSets")),
                         "error: resources/column.ssv: root element is ssv:ParameterSets, not ssv:ParameterSet"),
    "ssv namespace": (lambda e, b: _set(e, 1, SSV.replace("SSP1/SystemStructureParameterValues", "SSP2/Values")),
                      "error: resources/column.ssv: root element is http://ssp-standard.org/SSP2/Values:ParameterSet"),
    "two components, one name": (lambda e, b: _set(e, 0, SSD.replace('name="tire"', 'name="column"')),
                                 "error: Component 'column': two components have this name"),
    "connector direction": (lambda e, b: _set(e, 0, SSD.replace('"tau_load" kind="input"', '"tau_load" kind="output"')),
                            "error: Component 'column' connector 'tau_load': declared kind output, but the FMU "
                            "variable is input"),
    "factor abc": (lambda e, b: _set(e, 0, SSD.replace('factor="1.0"', 'factor="abc"')),
                   "error: Connection column.delta -> tire.delta LinearTransformation.factor: 'abc' is not a number"),
    "stop abc": (lambda e, b: _set(e, 0, SSD.replace('stopTime="0.05"', 'stopTime="abc"')),
                 "error: DefaultExperiment.stopTime: 'abc' is not a number"),
    "no source": (lambda e, b: _set(e, 0, SSD.replace(' source="resources/LuGreTire.fmu"', "")),
                  "error: Component 'tire'.source: has no source"),
    "bad CRC": (lambda e, b: e[1][2].update(crc=True), "error: Component 'column' ParameterBinding.source: cannot "
                                                       "unpack 'resources/column.ssv' (BadZipFile: Bad CRC-32"),
    "encrypted": (lambda e, b: e[2][2].update(encrypted=True), "error: Component 'column'.source: cannot unpack "
                                                               "'resources/SteeringColumn.fmu' (RuntimeError: File"),
    "compression method": (lambda e, b: e[2][2].update(method=True), "error: Component 'column'.source: cannot "
                                                                     "unpack 'resources/SteeringColumn.fmu' "
                                                                     "(NotImplementedError"),
    "file and folder": (lambda e, b: e.append(["resources/SteeringColumn.fmu/inner.txt", b"x", {}]),
                        None),   # the component's entry is still a file: it imports
    "folder source": (lambda e, b: e.append(["resources/dir/", b"", {}]) or _set(e, 0, _ssd(**{COLUMN: ("source", "resources/dir/")})),
                      "error: Component 'column'.source: 'resources/dir/' is a folder in the archive"),
    "name too long": (lambda e, b: _rename(e, 2, "resources/" + "c" * 300 + ".fmu"), None),   # imports
    "duplicated entry": (lambda e, b: e.append(["resources/SteeringColumn.fmu", b"other", {}]),
                         "error: Component 'column'.source: source 'resources/SteeringColumn.fmu': the archive holds "
                         "several entries named"),
    "no SSD": (lambda e, b: e.pop(0), "error: a.ssp has no SystemStructure.ssd"),
    "SSD DOCTYPE": (lambda e, b: _set(e, 0, SSD.replace('<?xml version="1.0" encoding="UTF-8"?>\n',
                                                        '<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY a "b">]>\n')),
                    "error: SystemStructure.ssd: has a DOCTYPE declaration"),
}


def _set(items, i, text):
    items[i][1] = text.encode()


def _rename(items, i, name):
    old = items[i][0]
    items[i][0] = name
    items[0][1] = items[0][1].replace(old.encode(), name.encode())


@pytest.mark.filterwarnings("ignore:Duplicate name")
@pytest.mark.parametrize("case", list(REFUSED))
def test_hostile_or_malformed_archive_is_one_line_error_and_reads_nothing_outside(case, fmus, bait, tmp_path,
                                                                                 private_tmp):
    edit, message = REFUSED[case]
    items = entries(fmus)
    edit(items, bait)
    path = write_archive(tmp_path / "a.ssp", items)
    _watch_opens()
    OPENED.clear()
    code, err = cli("validate", path)
    if message is None:
        assert (code, err) == (0, "")
    else:
        assert code == 2 and err.startswith(message) and len(err.splitlines()) == 1, err
    assert not [p for p in OPENED if p.startswith(str(bait))], OPENED
    assert list(private_tmp.iterdir()) == []


@pytest.mark.parametrize("limit, value, message", [
    ("MAX_ENTRIES", 3, "error: a.ssp holds 4 entries, more than the limit 3 (MAX_ENTRIES)"),
    ("MAX_UNPACKED_BYTES", 10_000, "error: Component 'column'.source: the referenced entries unpack to more than "
                                   "10000 bytes (MAX_UNPACKED_BYTES)"),
    ("MAX_XML_BYTES", 100, "error: SystemStructure.ssd: 'SystemStructure.ssd' unpacks to"),
])
def test_limits_are_refused_by_name(limit, value, message, fmus, tmp_path, private_tmp, monkeypatch):
    monkeypatch.setattr(ssp_import, limit, value)
    code, err = cli("validate", write_archive(tmp_path / "a.ssp", entries(fmus)))
    assert code == 2 and err.startswith(message), err
    assert list(private_tmp.iterdir()) == []


def test_an_archive_of_more_entries_than_the_limit_is_refused_before_reading_them(fmus, tmp_path, private_tmp):
    items = entries(fmus) + [[f"resources/junk/{i}.txt", b"", {}] for i in range(ssp_import.MAX_ENTRIES)]
    code, err = cli("validate", write_archive(tmp_path / "a.ssp", items))
    assert (code, err) == (2, f"error: a.ssp holds {ssp_import.MAX_ENTRIES + 4} entries, more than the limit "
                              f"{ssp_import.MAX_ENTRIES} (MAX_ENTRIES)\n")
    assert list(private_tmp.iterdir()) == []


def test_a_referenced_entry_compressed_beyond_the_ratio_is_refused(fmus, tmp_path, private_tmp):
    padded = SSV.replace("<ssv:Parameters>", "<ssv:Parameters>" + " " * (4 * 1024 ** 2))
    code, err = cli("validate", write_archive(tmp_path / "a.ssp", entries(fmus, ssv=padded)))
    assert code == 2 and "more than the limit 200:1 (MAX_RATIO; a zip bomb?)" in err, err


# --- generated archives -----------------------------------------------------------------------------------------

NASTY = ["", "abc", "nan", "inf", "-1", "1e400", "0", "tire", "column", "input", "output", "inout", "parameter",
         "/etc/hostname", "../bait/bait.fmu", "resources/../../bait/bait.ssv", "file:///etc/hostname",
         "http://example.org/x.fmu", "resources/SteeringColumn.fmu#frag", "%2e%2e/x", "resources\\column.ssv",
         "resources/LuGreTire.fmu", "resources/column.ssv", "resources/", "c" * 300, "application/x-other"]
XPATHS = ["//ssd:Component", "//ssd:Connector", "//ssd:Connection", "//ssd:ParameterBinding", "//ssv:Parameter",
          "//ssv:Real", "//ssc:LinearTransformation", "//ssd:DefaultExperiment", "//ssd:System", "//ssc:Real"]
ATTRIBUTES = ["name", "source", "kind", "type", "startElement", "endConnector", "factor", "offset", "value",
              "stopTime", "startTime", "prefix", "implementation", "unit"]

xml_edit = st.one_of(
    st.tuples(st.just("set"), st.sampled_from(XPATHS), st.integers(0, 5), st.sampled_from(ATTRIBUTES),
              st.sampled_from(NASTY) | st.text(max_size=12)),
    st.tuples(st.just("drop"), st.sampled_from(XPATHS), st.integers(0, 5)),
    st.tuples(st.just("copy"), st.sampled_from(XPATHS), st.integers(0, 5)),
    st.tuples(st.just("unset"), st.sampled_from(XPATHS), st.integers(0, 5), st.sampled_from(ATTRIBUTES)),
)
byte_edit = st.one_of(st.tuples(st.just("truncate"), st.floats(0, 1)),
                      st.tuples(st.just("flip"), st.floats(0, 1), st.integers(1, 255)),
                      st.tuples(st.just("doctype"), st.sampled_from([BOMB.split("\n")[1], XXE.split("\n")[1]])))
zip_edit = st.one_of(
    st.tuples(st.just("entry"), st.integers(0, 3), st.sampled_from(["crc", "encrypted", "method", "symlink"])),
    st.tuples(st.just("remove"), st.integers(0, 3)),
    st.tuples(st.just("duplicate"), st.integers(0, 3)),
    st.tuples(st.just("extra"), st.sampled_from(["resources/big.bin", "resources/column.ssv/x", "/abs/x", "../up"])),
    st.tuples(st.just("cut archive"), st.floats(0, 1)),
)
COUNT = {}   # (command, exit code) -> generated archives


def _apply_xml(text, edits):
    try:
        root = etree.fromstring(text)
    except etree.XMLSyntaxError:
        return text
    for edit in edits:
        nodes = root.xpath(edit[1], namespaces=dict(NS, c="urn:eps-cosim:ssp-master:1"))
        if not nodes:
            continue
        node = nodes[edit[2] % len(nodes)]
        if edit[0] == "set":
            node.set(edit[3], "".join(ch for ch in edit[4] if ch.isprintable()))
        elif edit[0] == "unset":
            node.attrib.pop(edit[3], None)
        elif edit[0] == "drop" and node.getparent() is not None:
            node.getparent().remove(node)
        elif edit[0] == "copy" and node.getparent() is not None:
            node.getparent().append(etree.fromstring(etree.tostring(node)))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


def _apply_bytes(data, edit):
    if edit[0] == "truncate":
        return data[:int(edit[1] * len(data))]
    if edit[0] == "flip" and data:
        i = min(int(edit[1] * len(data)), len(data) - 1)
        return data[:i] + bytes([data[i] ^ edit[2]]) + data[i + 1:]
    if edit[0] == "doctype":
        return data.replace(b"?>\n", b"?>\n" + edit[1].encode() + b"\n", 1)
    return data


@pytest.mark.filterwarnings("ignore:Duplicate name")
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                   HealthCheck.too_slow])
@given(ssd_edits=st.lists(xml_edit, max_size=3), ssv_edits=st.lists(xml_edit, max_size=2),
       raw=st.lists(st.tuples(st.sampled_from([0, 1]), byte_edit), max_size=1), zips=st.lists(zip_edit, max_size=2),
       command=st.sampled_from(["validate", "validate", "validate", "run"]))
def test_generated_archives_exit_0_1_or_2_without_traceback_leftovers_or_reads_outside(
        fmus, bait, tmp_path, ssd_edits, ssv_edits, raw, zips, command):
    # a binding the importer ignores (a dropped ssv:Real leaves a parameter without a value) is a warning line
    _check_generated(fmus, bait, tmp_path, SSD, ssd_edits, ssv_edits, raw, zips, command, warned=True)


# the same archive with the master settings cosim's export writes (cosim.apps.ssp_export), whose values are mutated too
MASTER_NS = "urn:eps-cosim:ssp-master:1"
SSD_MASTER = SSD.replace('<ssd:DefaultExperiment startTime="0.0" stopTime="0.05"/>', f"""\
<ssd:DefaultExperiment startTime="0.0" stopTime="0.05">
    <ssd:Annotations>
      <ssc:Annotation type="org.eps-cosim.master">
        <cosim:Master xmlns:cosim="{MASTER_NS}" algorithm="gauss_seidel" step="0.001" outputInterval="0.002">
          <cosim:Component name="column" order="0"/>
          <cosim:Component name="tire" order="1" step="0.002" exchange="sampled"/>
          <cosim:Outputs><cosim:Output name="column.delta"/><cosim:Output name="tire.tau_load"/></cosim:Outputs>
        </cosim:Master>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>""")
MASTER_PATHS = ["//c:Master", "//c:Component", "//c:Outputs", "//c:Output", "//ssc:Annotation"]
MASTER_ATTRIBUTES = ["algorithm", "step", "outputInterval", "abortAbove", "inputDerivatives", "order", "exchange",
                     "samplingParameter", "tolerance", "maxIterations", "scheme", "name", "type"]
master_edit = st.one_of(
    st.tuples(st.just("set"), st.sampled_from(MASTER_PATHS), st.integers(0, 3), st.sampled_from(MASTER_ATTRIBUTES),
              st.sampled_from(NASTY + ["jacobi", "sampled", "0.0005", "3", "rollback", "tau_load"]) | st.text(max_size=8)),
    st.tuples(st.just("drop"), st.sampled_from(MASTER_PATHS), st.integers(0, 3)),
    st.tuples(st.just("copy"), st.sampled_from(MASTER_PATHS), st.integers(0, 3)),
    st.tuples(st.just("unset"), st.sampled_from(MASTER_PATHS), st.integers(0, 3), st.sampled_from(MASTER_ATTRIBUTES)),
)


@pytest.mark.filterwarnings("ignore:Duplicate name")
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                   HealthCheck.too_slow])
@given(ssd_edits=st.lists(master_edit, min_size=1, max_size=3),
       command=st.sampled_from(["validate", "validate", "validate", "run"]))
def test_generated_master_annotations_exit_0_1_or_2_without_traceback(fmus, bait, tmp_path, ssd_edits, command):
    # an attribute or element the importer does not know is a warning line before the result (or the error line)
    _check_generated(fmus, bait, tmp_path, SSD_MASTER, ssd_edits, [], [], [], command, warned=True)


def test_the_master_annotation_of_the_fuzzed_archive_applies(fmus, tmp_path):
    scenario = load_ssp(write_archive(tmp_path / "a.ssp", entries(fmus, ssd=SSD_MASTER)))
    assert scenario.ssp_warnings == [] and scenario.ssp_notes == []
    assert scenario.data["run"]["order"] == ["column", "tire"]
    assert scenario.data["components"]["tire"]["exchange"] == "sampled"
    assert scenario.data["run"]["outputs"] == ["column.delta", "tire.tau_load"]


def _check_generated(fmus, bait, tmp_path, ssd, ssd_edits, ssv_edits, raw, zips, command, warned=False):
    """Build the archive from `ssd` with the edits, run `command` on it: exit 0, 1 or 2, a one-line error (after
    warning lines, when `warned`), nothing read outside the archive, nothing left in the temporary folder."""
    items = entries(fmus, ssd=ssd)
    items[0][1] = _apply_xml(items[0][1], ssd_edits)
    items[1][1] = _apply_xml(items[1][1], ssv_edits)
    for which, edit in raw:
        items[which][1] = _apply_bytes(items[which][1], edit)
    cut = None
    for edit in zips:
        if edit[0] == "entry" and len(items) > edit[1]:
            items[edit[1]][2] = dict(items[edit[1]][2], **{edit[2]: True})
        elif edit[0] == "remove" and len(items) > edit[1]:
            items.pop(edit[1])
        elif edit[0] == "duplicate" and len(items) > edit[1]:
            items.append(list(items[edit[1]]))
        elif edit[0] == "extra":
            items.append([edit[1], b"\0" * 100_000, {}])
        elif edit[0] == "cut archive":
            cut = edit[1]
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    private = folder / "tmp"
    private.mkdir()
    path = write_archive(folder / "a.ssp", items)
    if cut is not None:
        data = path.read_bytes()
        path.write_bytes(data[:int(cut * len(data))])
    _watch_opens()
    OPENED.clear()
    saved, tempfile.tempdir = tempfile.tempdir, str(private)
    try:
        if command == "run":
            code, err = cli("run", path, "--out", folder / "out", "--no-plots", "--quiet")
            loaded.remove_extracted()
        else:
            code, err = cli("validate", path)
    finally:
        tempfile.tempdir = saved
    COUNT[command, code] = COUNT.get((command, code), 0) + 1
    assert code in (0, 1, 2), err
    assert "Traceback" not in err
    if code == 2:
        lines = err.strip().splitlines()
        if warned:
            assert all(line.startswith("warning: ") for line in lines[:-1]), err
            lines = lines[-1:]
        assert lines[0].startswith("error: ") and len(lines) == 1, err
    assert not [p for p in OPENED if p.startswith(str(bait))], OPENED
    assert list(private.iterdir()) == [], list(private.iterdir())


def test_zz_report_how_many_generated_archives_ran():
    """Prints the number of generated archives of the test above (run with -s to see it)."""
    if COUNT:
        shown = ", ".join(f"{command} exit {code}: {n}" for (command, code), n in sorted(COUNT.items()))
        print(f"\ngenerated SSP archives checked: {sum(COUNT.values())} ({shown})")
        assert sum(COUNT.values()) >= 300

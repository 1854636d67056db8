"""FMU import of every FMI type, of FMUs without continuous states, and the checks at load
(cosim.fmi.importer), on FMUs built here from tests/fmus/:

* every case of docs/fmu.md's import table (tests/fmus/cases.py) within its bound of the closed form,
  on both backends: a staircase counter without states (Int32, UInt64, Boolean and discrete Float64
  outputs held between events; FMI 2 Integer/Boolean/Real), a Float32 input set with fmi3SetFloat32
  and a discrete Int32 input set in event mode, a Dahlquist Co-Simulation whose last row is the step
  that ends there (0.9^100), an FMU the DAE carries nothing of;
* the test FMUs really refuse what the importer must avoid (the Float64 setter on a Float32 input,
  a discrete input outside event mode), so the runs above prove the importer's calls;
* refused at load, naming what and with no FMU code loaded: clocks (a Clock variable, ScheduledExecution
  only), an array variable, a pre-release fmiVersion, a UTF-16 model description with a DTD;
  an ``outputs`` entry naming a String output.
"""

import zipfile

import pytest

fmpy = pytest.importorskip("fmpy", reason="FMU support is the optional extra .[fmu] (fmpy is not installed)")

from cosim.core.errors import SceneError  # noqa: E402
from cosim.fmi.importer.archive import FmuError, inspect  # noqa: E402
from cosim.fmi.importer.component import FmuComponent, FmuParams  # noqa: E402
from cosim.io.scene import loads  # noqa: E402

from fmus import build as fmu_build  # noqa: E402  (tests/fmus/build.py)
from fmus import cases  # noqa: E402  (tests/fmus/cases.py)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("typed-fmus")


@pytest.mark.parametrize("backend", ["native", "reference"])
@pytest.mark.parametrize("case", cases.CASES, ids=lambda c: f"{c.model}-{c.interface}-fmi{c.version}")
def test_each_import_case_matches_its_closed_form(case, backend, folder):
    err = cases.run_case(case, backend, folder)
    assert err <= case.bound, f"{case.name} ({case.interface}, FMI {case.version}): error {err:.3e}"


def test_typed_outputs_are_recorded_with_their_type(folder):
    c = FmuComponent("c", FmuParams(path=str(fmu_build.build("counter", 3, folder))))
    docs = {v.name: v.description for v in c.algebraics}
    assert "FMI Int32, discrete" in docs["count"] and "FMI UInt64" in docs["total"]
    assert "FMI Boolean" in docs["odd"] and "FMI Float64, discrete" in docs["level"]
    assert "label" not in docs                      # a String output is not an unknown of the DAE


def test_the_typed_fmu_refuses_what_the_importer_must_avoid(folder):
    """The negative control of the typed case: this FMU refuses fmi3SetFloat64 on its Float32 input
    and a discrete input set in continuous-time mode."""
    from fmpy.fmi3 import FMU3Model
    path = fmu_build.build("typed", 3, folder)
    d = folder / "typed-unzipped"
    with zipfile.ZipFile(path) as z:
        z.extractall(d)
    fmu = FMU3Model(guid="{cosim-test-typed}", unzipDirectory=str(d), modelIdentifier="typed3", instanceName="t")
    fmu.instantiate()
    try:
        fmu.enterInitializationMode()
        fmu.setInt32([4], [2])                      # accepted in initialisation mode
        fmu.exitInitializationMode()
        fmu.updateDiscreteStates()
        fmu.enterContinuousTimeMode()
        with pytest.raises(Exception):
            fmu.setFloat64([100], [1.0])
        with pytest.raises(Exception):
            fmu.setInt32([4], [3])                  # a discrete input outside event mode
        fmu.setFloat32([100], [1.5])
        fmu.enterEventMode()
        fmu.setInt32([4], [3])                      # in event mode it is accepted
    finally:
        fmu.freeInstance()


def test_a_string_output_cannot_be_chosen_as_an_unknown(folder):
    with pytest.raises(FmuError, match="'label', which is a String output"):
        FmuComponent("c", FmuParams(path=str(fmu_build.build("counter", 3, folder)), outputs=("label",)))


# -- refused at load ---------------------------------------------------------------------------------

@pytest.fixture
def marker(tmp_path, monkeypatch):
    path = tmp_path / "loaded.txt"
    monkeypatch.setenv("COSIM_TEST_FMU_MARKER", str(path))
    return path


def _with_description(src, dst, edit):
    """A copy of the archive whose modelDescription.xml is edit(text) (bytes: written as they are)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                out = edit(data.decode())
                data = out if isinstance(out, bytes) else out.encode()
            zout.writestr(info.filename, data)
    return dst


def _refused(path, marker, *needles):
    text = f'[experiment]\nduration = "1 s"\n[components.f]\ntype = "fmu"\nparams = {{ path = "{path}" }}\n'
    with pytest.raises(SceneError) as info:
        loads(text)
    msg = str(info.value)
    assert "components.f" in msg and str(path) in msg
    for needle in needles:
        assert needle in msg, msg
    assert not marker.exists(), "the refused FMU's library was loaded"
    return msg


@pytest.fixture(scope="module")
def counter3(folder):
    return fmu_build.build("counter", 3, folder)


def test_a_clock_variable_is_refused_naming_it(counter3, tmp_path, marker):
    bad = _with_description(counter3, tmp_path / "clock.fmu", lambda t: t.replace(
        "  </ModelVariables>", '    <Clock name="tick" valueReference="30" causality="input" intervalVariability="constant"'
                               ' intervalDecimal="0.1"/>\n  </ModelVariables>'))
    _refused(bad, marker, "'tick' is a Clock variable", "clocked FMUs")


def test_a_clocked_variable_is_refused_naming_it(counter3, tmp_path, marker):
    bad = _with_description(counter3, tmp_path / "clocked.fmu",
                            lambda t: t.replace('name="level" valueReference="2"', 'name="level" valueReference="2" clocks="30"'))
    _refused(bad, marker, "'level' is clocked", "not supported")


def test_scheduled_execution_only_is_refused_as_such(counter3, tmp_path, marker):
    def edit(t):
        start = t.index("  <ModelExchange")
        end = t.index("  <UnitDefinitions>")
        return t[:start] + '  <ScheduledExecution modelIdentifier="counter3"/>\n' + t[end:]
    msg = _refused(_with_description(counter3, tmp_path / "se.fmu", edit), marker, "ScheduledExecution",
                   "not support")
    assert "neither ModelExchange nor CoSimulation" not in msg


def test_an_array_variable_is_refused_at_load_naming_it(counter3, tmp_path, marker):
    bad = _with_description(counter3, tmp_path / "array.fmu", lambda t: t.replace(
        "  </ModelVariables>", '    <Float64 name="gains" valueReference="31" causality="parameter" variability="fixed"'
                               ' start="1 2 3"><Dimension start="3"/></Float64>\n  </ModelVariables>'))
    _refused(bad, marker, "'gains' is an array", "<Dimension>")


@pytest.mark.parametrize("version", ["3.0-beta.2", "3.0.1", "3", "2.0rc1", " 3.0"])
def test_an_fmi_version_other_than_exactly_2_0_or_3_0_is_refused(counter3, tmp_path, marker, version):
    bad = _with_description(counter3, tmp_path / "v.fmu", lambda t: t.replace('fmiVersion="3.0"', f'fmiVersion="{version}"'))
    _refused(bad, marker, repr(version), "exactly")


def test_a_utf16_description_with_a_dtd_and_an_entity_is_refused(counter3, tmp_path, marker):
    def edit(t):
        body = t.split("?>", 1)[1]
        doc = '<?xml version="1.0" encoding="UTF-16"?>\n<!DOCTYPE fmiModelDescription [<!ENTITY a "aaaa">]>' + body
        return doc.encode("utf-16")
    bad = _with_description(counter3, tmp_path / "utf16.fmu", edit)
    assert b"<!DOCTYPE" not in zipfile.ZipFile(bad).read("modelDescription.xml")   # a byte search misses it
    _refused(bad, marker, "DTD")


def test_a_utf16_description_without_a_dtd_is_read(counter3, tmp_path):
    def edit(t):
        return ('<?xml version="1.0" encoding="UTF-16"?>' + t.split("?>", 1)[1]).encode("utf-16")
    info = inspect(_with_description(counter3, tmp_path / "utf16ok.fmu", edit))
    assert info.fmi_version == 3 and info.by_name["count"].type == "Int32"


def test_the_docs_table_lists_every_case_within_its_bound():
    """docs/fmu.md carries tests/fmus/cases.py's printed table: every case has its row, and the
    errors written there are within the bounds these tests enforce."""
    from pathlib import Path
    text = (Path(__file__).resolve().parents[2] / "docs" / "fmu.md").read_text()
    for c in cases.CASES:
        head = f"| {c.name} | {c.types} | {c.interface} | {c.version}.0 | "
        assert head in text, head
        row = text[text.index(head) + len(head):].split("\n", 1)[0]
        errs = [float(x) for x in row.strip(" |").split(" | ")]
        assert len(errs) == 2 and max(errs) <= c.bound, (c.name, errs)

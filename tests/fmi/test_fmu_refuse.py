"""FMUs that must be refused before any of their native code is loaded (cosim.fmi.importer.archive), each
with a clear message naming the file and the reason: a corrupt archive, a missing binary, a binary
for another platform only, FMI 1.0, an entry whose path escapes the archive's folder (``..``,
absolute, a symbolic link), a DTD in the model description, a connection to a variable the FMU
lacks. The test FMUs load a marker hook when their library is loaded (tests/fmus/marker.h): the
marker file stays absent for every refusal, and appears for an FMU that is accepted and run.
Without fmpy the scene says what to install, and scenes without an FMU still run.
"""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.core.errors import SceneError
from cosim.io.scene import loads

pytest.importorskip("fmpy", reason="FMU support is the optional extra .[fmu] (fmpy is not installed)")

from fmus import build as fmu_build  # noqa: E402  (tests/fmus/build.py)

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    return fmu_build.build("linear", 3, tmp_path_factory.mktemp("good"))


@pytest.fixture
def marker(tmp_path, monkeypatch):
    path = tmp_path / "loaded.txt"
    monkeypatch.setenv("COSIM_TEST_FMU_MARKER", str(path))
    return path


def rewrite(src: Path, dst: Path, drop=(), rename=None, replace=None, add=()):
    """A copy of the archive with entries dropped, renamed or rewritten, and entries added."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if info.filename in drop:
                continue
            data = zin.read(info.filename)
            name = (rename or {}).get(info.filename, info.filename)
            if replace and info.filename in replace:
                data = replace[info.filename](data)
            zout.writestr(name, data)
        for item in add:
            if isinstance(item, zipfile.ZipInfo):
                zout.writestr(item, b"x")
            else:
                zout.writestr(item, b"x")
    return dst


def scene_text(path, connection=None):
    text = f'''
[experiment]
duration = "1 s"
output_interval = "0.1 s"
[components.osc]
type = "fmu"
params = {{ path = "{path}" }}
'''
    if connection:
        text += f'[[connections]]\nfrom = "{connection[0]}"\nto = "{connection[1]}"\n'
    return text


def refused(path, marker, *needles, connection=None, key="components.osc"):
    with pytest.raises(SceneError) as info:
        loads(scene_text(path, connection))
    msg = str(info.value)
    for needle in needles:
        assert needle in msg, msg
    assert key in msg
    assert not marker.exists(), "the refused FMU's library was loaded"
    return msg


def test_an_accepted_fmu_does_load_its_library(good, marker):
    # the positive control: the marker hook works, so its absence below means "never loaded"
    from cosim.solver.simulate import run
    run(loads(scene_text(good)))
    assert marker.read_text().startswith("loaded")


def test_a_corrupt_archive_is_refused(good, tmp_path, marker):
    bad = tmp_path / "corrupt.fmu"
    data = good.read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    refused(bad, marker, "corrupt", str(bad))
    flipped = tmp_path / "crc.fmu"
    raw = bytearray(data)
    with zipfile.ZipFile(good) as z:   # flip a byte inside the first stored member's data
        info = z.infolist()[0]
        start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    raw[start + 5] ^= 0xFF
    flipped.write_bytes(bytes(raw))
    refused(flipped, marker, "corrupt")
    text = tmp_path / "text.fmu"
    text.write_text("not a zip")
    refused(text, marker, "not a zip file")


def test_a_missing_binary_is_refused(good, tmp_path, marker):
    bad = rewrite(good, tmp_path / "nobin.fmu", drop=("binaries/x86_64-linux/linear3.so",))
    refused(bad, marker, "binary", "missing", "binaries/x86_64-linux/linear3.so")


def test_a_binary_for_another_platform_is_refused(good, tmp_path, marker):
    bad = rewrite(good, tmp_path / "win.fmu", rename={"binaries/x86_64-linux/linear3.so": "binaries/x86_64-windows/linear3.dll"})
    refused(bad, marker, "no binary for this platform", "x86_64-windows", "x86_64-linux")


def test_fmi_1_is_refused(good, tmp_path, marker):
    bad = rewrite(good, tmp_path / "fmi1.fmu",
                  replace={"modelDescription.xml": lambda d: d.replace(b'fmiVersion="3.0"', b'fmiVersion="1.0"')})
    refused(bad, marker, "FMI version '1.0' is not supported", "2.0 and 3.0")


@pytest.mark.parametrize("entry", ["../escape.txt", "resources/../../escape.txt", "/etc/escape.txt", "C:/escape.txt"])
def test_an_entry_escaping_the_archive_folder_is_refused(good, tmp_path, marker, entry):
    bad = rewrite(good, tmp_path / "escape.fmu", add=(entry,))
    refused(bad, marker, "refused", "must stay inside its folder")
    assert not (tmp_path.parent / "escape.txt").exists()


def test_a_symbolic_link_entry_is_refused(good, tmp_path, marker):
    link = zipfile.ZipInfo("resources/link")
    link.external_attr = (0o120777 << 16)
    bad = rewrite(good, tmp_path / "link.fmu", add=(link,))
    refused(bad, marker, "symbolic link")


def test_a_model_description_with_a_dtd_is_refused(good, tmp_path, marker):
    bomb = b'<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY a "aaaa">]>\n'
    bad = rewrite(good, tmp_path / "dtd.fmu",
                  replace={"modelDescription.xml": lambda d: bomb + d.split(b"?>", 1)[1]})
    refused(bad, marker, "DTD")


def test_a_connection_to_a_variable_the_fmu_lacks_is_refused(good, tmp_path, marker):
    refused(good, marker, "'osc.pressure'", "is not a variable", "osc.x1, osc.x2, osc.y",
            connection=("osc.pressure", "osc.u"), key="connections[0]")


def test_a_parameter_the_fmu_lacks_is_refused_with_a_hint(good, marker):
    with pytest.raises(SceneError) as info:
        loads(scene_text(good).replace(f'path = "{good}"', f'path = "{good}", parameters = {{ kk = 2.0 }}'))
    assert "'kk'" in str(info.value) and "did you mean 'k'" in str(info.value)
    assert not marker.exists()


@pytest.mark.slow
def test_without_fmpy_the_cli_says_what_to_install_and_other_scenes_run(good, tmp_path):
    hide = tmp_path / "hide"
    (hide / "fmpy").mkdir(parents=True)
    (hide / "fmpy" / "__init__.py").write_text("raise ImportError('fmpy hidden by the test')\n")
    env = {**os.environ, "PYTHONPATH": f"{hide}{os.pathsep}{ROOT}"}
    scene = tmp_path / "s.toml"
    scene.write_text(scene_text(good))
    p = subprocess.run([sys.executable, "-m", "cosim", "run", str(scene), "-o", str(tmp_path / "o.nc")],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "pip install '.[fmu]'" in p.stderr and "Traceback" not in p.stderr
    q = subprocess.run([sys.executable, "-m", "cosim", "run", "oscillator", "-o", str(tmp_path / "d.nc"),
                        "--set", 'experiment.duration="1 s"'], capture_output=True, text=True, env=env,
                       cwd=tmp_path, timeout=120)
    assert q.returncode == 0, q.stderr


def test_a_connection_between_mismatched_units_is_refused(good, tmp_path, marker):
    text = scene_text(good).replace("[components.osc]", "[components.other]\ntype = \"fmu\"\n"
                                    f"params = {{ path = \"{good}\" }}\n[components.osc]")
    text += '[[connections]]\nfrom = "other.y"\nto = "osc.u"\n'    # other.y is a pressure (kPa -> Pa)
    with pytest.raises(SceneError) as info:
        loads(text)
    assert "other.y" in str(info.value) and "osc.u" in str(info.value)
    assert not marker.exists()


@pytest.mark.parametrize("old, new", [
    (b'valueReference="1"', b'valueReference="one"'),
    (b'valueReference="2"', b''),
    (b'derivative="1"', b'derivative="99"'),
    (b'<ContinuousStateDerivative valueReference="2"', b'<ContinuousStateDerivative valueReference="x"'),
    (b'start="4.0"', b'start="four"'),
    (b'<ModelVariables>', b'<ModelVariables><Float64/>'),
    (b'</fmiModelDescription>', b''),
    (b'fmiVersion="3.0"', b''),
    (b'factor="1000.0"', b'factor="lots"'),
    (b'unit="kPa"', b'unit="furlong"'),
])
def test_a_damaged_model_description_is_a_scene_error_never_a_crash(good, tmp_path, marker, old, new):
    def damage(d):
        assert old in d
        return d.replace(old, new, 1)
    bad = rewrite(good, tmp_path / "damaged.fmu", replace={"modelDescription.xml": damage})
    try:
        sc = loads(scene_text(bad))
    except SceneError as exc:
        assert "components.osc" in str(exc)
    else:   # a damage the importer tolerates must still run or fail cleanly
        from cosim.core.errors import CosimError
        from cosim.solver.simulate import run
        try:
            run(sc)
        except CosimError:
            pass


def test_scenes_with_an_fmu_pickle(good):
    import pickle
    sc = loads(scene_text(good))
    again = pickle.loads(pickle.dumps(sc))
    assert [v.name for v in again.components[0].states] == ["x1", "x2"]


@pytest.mark.parametrize("step, needle", [(None, "needs communication_step"), ('"1 ns"', "at least 1e-06 s"),
                                          ('"2 kg"', "communication_step"), ('"inf s"', "communication_step")])
def test_a_co_simulation_fmu_without_a_usable_communication_step_is_refused(good, marker, step, needle):
    extra = f', interface = "CoSimulation"' + (f", communication_step = {step}" if step else "")
    with pytest.raises(SceneError) as info:
        loads(scene_text(good).replace(f'path = "{good}"', f'path = "{good}"{extra}'))
    assert needle in str(info.value) and "components.osc" in str(info.value)
    assert not marker.exists()

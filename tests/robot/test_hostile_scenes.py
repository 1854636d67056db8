"""The attack pass of issue 21: hostile scenes thrown at ``cosim check`` and ``cosim run``.

The robot's scene (``phototaxis_stroke``: a table body, module 3, lamps) with one hostile value at a
time -- huge, negative, NaN and infinite numbers, strings where numbers go, deep nesting, enormous
arrays, unicode and overlong keys and strings, impossible geometry and composition -- and hostile
files. Every one must end with exit 2 and a message naming the key (``error: ...``), never a
traceback, never a hang (each command runs under an alarm), never exit 0. The counts are printed
(``pytest -s``) and kept in docs/robot.md, Limits.
"""

from __future__ import annotations

import contextlib
import io
import signal

import pytest
from hypothesis import HealthCheck, Phase, given, settings, strategies as st

from cosim.cli import main

SCENE = "phototaxis_stroke"
ALARM = 120          # s: a command still running after this is a hang (a loaded 2-core machine)
BODY = "components.body.params"
DEEP = "[" * 400 + "1" + "]" * 400
LONG = "x" * 200_000

# (the --set given, the key the message must name)
NUMBERS = [
    (f"{BODY}.c10=1e400", f"{BODY}.c10"), (f"{BODY}.c10=-20e3", f"{BODY}.c10"), (f"{BODY}.c10=nan", f"{BODY}.c10"),
    (f"{BODY}.c10=inf", f"{BODY}.c10"), (f"{BODY}.c10=-inf", f"{BODY}.c10"), (f"{BODY}.c10=0", f"{BODY}.c10"),
    (f"{BODY}.n_width=41", f"{BODY}.n_width"), (f"{BODY}.n_width=3", f"{BODY}.n_width"),
    (f"{BODY}.n_length=1000000", f"{BODY}.n_length"), (f"{BODY}.n_width={2 ** 63}", f"{BODY}.n_width"),
    (f"{BODY}.n_length=-14", f"{BODY}.n_length"), (f"{BODY}.table_points=1e9", f"{BODY}.table_points"),
    (f"{BODY}.initial_extension=5", f"{BODY}.initial_extension"),
    ("solver.rtol=nan", "solver.rtol"), ("solver.rtol=-1", "solver.rtol"), ("solver.atol=inf", "solver.atol"),
    ("solver.max_num_steps=-5", "solver.max_num_steps"), (f"solver.max_num_steps={2 ** 63}", "solver.max_num_steps"),
    (f"solver.max_num_steps={'9' * 5000}", "solver.max_num_steps"), ("solver.max_order=9", "solver.max_order"),
    ("experiment.duration=-3", "experiment.duration"), ("experiment.duration=inf", "experiment.duration"),
    ("experiment.output_interval=0", "experiment.output_interval"),
    ("experiment.output_interval=1e-12", "experiment.output_interval"),
    ("components.drive.params.period=nan", "components.drive.params.period"),
    ("components.drive.params.max_extension=1e308", "components.drive.params.max_extension"),
    ("components.world.params.lamp_power=[1e400, 600]", "components.world.params.lamp_power"),
    ("environment.temperature=-300", "environment.temperature"),
]
STRINGS = [
    (f"{BODY}.c10=abc", f"{BODY}.c10"), (f'{BODY}.c10=""', f"{BODY}.c10"), (f'{BODY}.c10="\\u0000"', f"{BODY}.c10"),
    (f'{BODY}.square_side="1e400 m"', f"{BODY}.square_side"), (f'{BODY}.c10="22 kPa^1e400"', f"{BODY}.c10"),
    (f'{BODY}.c10="2 kPa**99999"', f"{BODY}.c10"), (f'{BODY}.c10="20 furlongs"', f"{BODY}.c10"),
    (f'{BODY}.square_side="{LONG}"', f"{BODY}.square_side"), (f'{BODY}.fidelity="{LONG}"', f"{BODY}.fidelity"),
    (f"{BODY}.fidelity=3", f"{BODY}.fidelity"), (f"{BODY}.n_width=true", f"{BODY}.n_width"),
    ('components.body.type="kirigami_body\\u200b"', "components.body.type"),
    ('solver.backend="../../bin/sh"', "solver.backend"), ('experiment.record=""', "experiment.record"),
    ('modules.eyes.kind="3"', "modules.eyes.kind"), ("modules.eyes.side=5", "modules.eyes.side"),
    ('modules.eyes.site_normal="north"', "modules.eyes.site_normal"),
    ('components.world.params.lamp_x="0.6 m"', "components.world.params.lamp_x"),
]
STRUCTURE = [
    (f"{BODY}.c10={DEEP}", f"{BODY}.c10"), ("modules.eyes.strip=" + DEEP, "modules.eyes.strip"),
    (f"{BODY}.c10=[{', '.join(['1'] * 100_000)}]", f"{BODY}.c10"),
    (f"components.world.params.lamp_power=[{', '.join(['600'] * 100_000)}]", "components.world.params"),
    (f"{BODY}.c10={{a = 1}}", f"{BODY}.c10"), ("components.body=3", "components.body"),
    ("components.body.params=[1, 2]", "components.body.params"), ("modules=7", "modules"),
    ("modules.eyes=[]", "modules.eyes"), ("connections={}", "connections"),
    (f"{BODY}.ñandú=1", f"{BODY}.ñandú"), (f"{BODY}.ボディ=1", f"{BODY}.ボディ"), ("solver.🚀=1", "solver.🚀"),
    (f"{BODY}.{'k' * 5000}=1", f"{BODY}.kkkk"), ("components.ghost.type=\"🚀\"", "components.ghost.type"),
    ('components.a\u0301.type="kirigami_body"', "2 kirigami_body components (body, a\u0301)"),
]
PHYSICS = [   # possible to type, impossible to build (issue 21 item 3)
    (f'{BODY}={{fidelity = "table", hinge_length = "5 cm", square_side = "1 cm"}}', f"{BODY}.hinge_length"),
    (f'{BODY}={{fidelity = "table", square_side = "1 nm", hinge_length = "1 mm"}}', f"{BODY}.square_side"),
    (f'{BODY}={{fidelity = "table", square_side = "3 m"}}', f"{BODY}.square_side"),
    ("modules.eyes.module={kind = 1}", "modules.eyes.module.kind"),
    ("modules.eyes.module={n_length = 30}", "modules.eyes.module.n_length"),
    ('modules.lock={kind = 6, side = "left", first = 6}', "components.lock.params.first"),
    ("modules.eyes.first=12", "components.eyes_left.params.squares"),
    ("modules.eyes.first=-1", "modules.eyes.first"), ("modules.eyes.squares=1e30", "modules.eyes.squares"),
    ("modules.eyes.kind=6.5", "modules.eyes.kind"),
]
CASES = NUMBERS + STRINGS + STRUCTURE + PHYSICS
RUN_CASES = [NUMBERS[0], NUMBERS[16], STRINGS[4], STRUCTURE[3], PHYSICS[0], PHYSICS[3], PHYSICS[5]]
COUNTS = {"check": 0, "run": 0, "files": 0, "hypothesis": 0}


class Hang(Exception):
    pass


def _alarm(signum, frame):
    raise Hang(f"still running after {ALARM} s")


def _cli(argv) -> tuple[int, str]:
    """Run the command line in this process under an alarm; (exit code, stderr). Anything but a
    return from main -- an exception of any kind -- fails the test with its traceback."""
    err = io.StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(ALARM)
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            code = main(argv)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, err.getvalue()


def _refused(code: int, err: str, key: str) -> None:
    assert code == 2, f"exit {code}, expected 2:\n{err[-2000:]}"
    assert err.startswith("error: "), err[-2000:]
    assert "Traceback" not in err
    assert key in err, f"the message does not name {key!r}:\n{err[:2000]}"
    assert len(err) < 20_000, "a message that repeats a hostile value whole"


@pytest.mark.parametrize("item, key", CASES, ids=[f"{i}" for i in range(len(CASES))])
def test_a_hostile_value_is_refused_by_check_with_its_key(item, key):
    code, err = _cli(["check", SCENE, "--set", item])
    _refused(code, err, key)
    COUNTS["check"] += 1


@pytest.mark.parametrize("item, key", RUN_CASES, ids=[f"{i}" for i in range(len(RUN_CASES))])
def test_a_hostile_value_is_refused_by_run_before_solving(item, key, tmp_path):
    out = tmp_path / "out.nc"
    code, err = _cli(["run", SCENE, "--no-plot", "-o", str(out), "--max-wall", "60", "--set", item])
    _refused(code, err, key)
    assert not out.exists() and not list(tmp_path.iterdir())     # nothing written, not even partial results
    COUNTS["run"] += 1


def _files():
    yield "binary", b"\x00\xff\xfe\x00" * 1000, "scene"
    yield "deep tables", ("[" + ".".join(["a"] * 2000) + "]\nx = 1\n").encode(), "scene"
    yield "deep arrays", f"x = {'[' * 100_000}".encode(), "scene"
    yield "utf-16 without a table", "x = 1\n".encode("utf-16"), "x"
    yield "truncated", b'[components.body]\ntype = "kirigami_body"\nparams = { n_width = ', "scene"
    yield "huge integer", f"[solver]\nmax_num_steps = {'7' * 6000}\n".encode(), "solver.max_num_steps"
    yield "no components", b"[meta]\nname = 'x'\n", "components"
    yield "over 16 MiB", b"#" * (17 * 2 ** 20), "scene"


@pytest.mark.parametrize("name, data, key", list(_files()), ids=[n for n, _, _ in _files()])
def test_a_hostile_file_is_refused_with_its_key(name, data, key, tmp_path):
    path = tmp_path / "scene.toml"
    path.write_bytes(data)
    for command in (["check", str(path)], ["run", str(path), "--no-plot", "-o", str(tmp_path / "o.nc")]):
        code, err = _cli(command)
        _refused(code, err, key)
    COUNTS["files"] += 1


HOSTILE_VALUES = st.one_of(
    st.integers(min_value=-(2 ** 70), max_value=2 ** 70).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(lambda x: {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(
        repr(x), repr(x))),
    st.text(max_size=30).map(lambda s: '"' + s.encode("unicode_escape").decode().replace('"', '\\"') + '"'),
    st.sampled_from(["1e400", "-1e400", '"1e400 m"', '"22 kPa^1e400"', "[]", "{}", "[1, [2, [3]]]", DEEP, "true"]),
)
TARGETS = [f"{BODY}.{k}" for k in ("c10", "n_width", "n_length", "square_side", "hinge_thickness",
                                   "hinge_length", "opening_angle", "table_points", "layer_thickness")] + \
          [f"modules.eyes.{k}" for k in ("kind", "first", "squares", "length", "site_normal")] + \
          ["solver.rtol", "solver.max_num_steps", "experiment.duration"]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          phases=[Phase.explicit, Phase.reuse, Phase.generate])   # no shrinking: each example loads a scene
@given(st.sampled_from(TARGETS), HOSTILE_VALUES)
def test_random_hostile_values_never_crash_hang_or_pass_as_nonsense(target, value):
    code, err = _cli(["check", SCENE, "--set", f"{target}={value}"])
    assert code in (0, 2), err[-2000:]
    assert "Traceback" not in err
    if code == 2:   # refused: each problem names a key of the section set, or a component it expands into
        assert err.startswith("error: ") and len(err) < 20_000, err[:2000]
        keys = [line.split(":", 1)[0].strip() for line in err.splitlines()[1:] if line.strip()]
        section = target.split(".", 1)[0]
        assert keys and all(k.startswith((section, "components.", "--set")) for k in keys), err[:2000]
    COUNTS["hypothesis"] += 1


def test_zz_report_the_counts():
    print(f"\nattack pass: {COUNTS['check']} hostile values refused by check, {COUNTS['run']} by run before "
          f"solving, {COUNTS['files']} hostile files by both, {COUNTS['hypothesis']} random values without a "
          f"crash, hang or traceback")

"""Every shell example of the README and the docs runs: each command a user could type (``cosim ...``,
``python experiments/...``), in a fresh folder, with this environment's ``cosim`` first on PATH, exits 0
or the code its comment says (``cosim run nope.toml   # exit 2``). A page's examples run in its order in
one folder, its Python blocks too (as ``python block.py``; those of the README and docs/api.md run in
tests/test_api.py).

What a block holds:

- ```` ```sh ````, ```` ```bash ```` and ```` ```shell ```` blocks: every line is a command (``\\``
  continues a line, ``;`` separates commands, ``#`` starts a comment); ```` ```console ```` blocks: the
  lines after ``$ `` (the rest is output).
- A command with a placeholder in capitals (``cosim COMMAND --help``, ``cosim plot OUT.nc``) or ``...`` is
  a synopsis, not an example: it is not run.
- ``make run`` and ``make test`` are not run here: the first is the full default scene (``cosim run``
  covers it) and the second is this suite itself.

A long example is shortened the same way for every command of its block by an annotation on the lines
just before the block, ``<!-- test: SUBCOMMAND ARGS -->``: ARGS are appended to each ``cosim SUBCOMMAND``
of the block (``<!-- test: run --set experiment.duration="5 s" -->``; a later ``--set`` wins).
``<!-- test: skip REASON -->`` skips a block that cannot run on one machine, with its reason. Pages this
suite's docs helpers do not own (plots.md) carry their annotations in ``ANNOTATIONS`` below, keyed
by the block's first line, until they carry them inline.

The folder holds what the examples name as a user's own files, ``my_scene.toml`` (the bundled crawler
over 6 s), and copies of ``cosim/scenes/`` and ``experiments/`` for examples that name them by their path
in a checkout.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(sh|bash|shell|console|python)\s*$")
SHELL = {"sh", "bash", "shell", "console"}
# their python blocks run in-process in tests/test_api.py
PYTHON_ELSEWHERE = {"README.md", "api.md"}
ANNOTATION = re.compile(r"^<!--\s*test:\s*(?P<body>.*?)\s*-->\s*$")
PLACEHOLDER = re.compile(r"(?<![\w.-])[A-Z][A-Z_]+(?![\w-])|\.\.\.")
EXIT = re.compile(r"\bexit (\d+)\b")
NOT_RUN = {("make", "run"), ("make", "test"), ("make", "test-fast")}

ANNOTATIONS = {
    ("plots.md", "cosim run phototaxis --set experiment.duration='\"20 s\"' -o photo.nc   # photo.nc, photo.png, "
                 "photo.trajectory.png"): ['run --set experiment.duration="6 s"', "animate --fps 5"],
}


@dataclass
class Block:
    page: Path
    line: int
    kind: str
    lines: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def id(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def blocks(page: Path) -> list[Block]:
    found, current, notes = [], None, []
    for n, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
        if current is not None:
            if line.startswith("```"):
                found.append(current)
                current = None
            else:
                current.lines.append(line)
        elif m := FENCE.match(line):
            current = Block(page, n, m[1], notes=notes)
            notes = []
        elif m := ANNOTATION.match(line):
            notes = [*notes, m["body"]]
        elif line.strip():
            notes = []
    for b in found:
        b.notes = b.notes or ANNOTATIONS.get((b.page.name, b.lines[0] if b.lines else ""), [])
    return found


def _lines(block: Block) -> list[str]:
    """The block's command lines: continuations joined; for a console block, only its ``$`` lines."""
    out, pending = [], ""
    for raw in block.lines:
        if block.kind == "console":
            if not raw.startswith("$ ") and not pending:
                continue
            raw = raw[2:] if raw.startswith("$ ") else raw
        if raw.rstrip().endswith("\\"):
            pending += raw.rstrip()[:-1] + " "
            continue
        out.append(pending + raw)
        pending = ""
    return [line for line in out if line.strip() and not line.lstrip().startswith("#")]


def _split_comment(line: str) -> tuple[str, str]:
    """The command and its comment: a ``#`` outside quotes, at the start of a word."""
    quote = None
    for k, ch in enumerate(line):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (k == 0 or line[k - 1].isspace()):
            return line[:k], line[k:]
    return line, ""


def commands(block: Block) -> list[tuple[list[str], int]]:
    """(argv, expected exit code) of each command a user would type, synopses and ``make`` left out."""
    if block.kind not in SHELL:
        return []
    extra = {}
    for note in block.notes:
        sub, *args = shlex.split(note)
        extra.setdefault(sub, []).extend(args)
    out = []
    for line in _lines(block):
        line, comment = _split_comment(line)
        lexer = shlex.shlex(line, posix=True, punctuation_chars=";")
        lexer.whitespace_split = True
        tokens = list(lexer)
        code = int(m[1]) if (m := EXIT.search(comment)) else 0
        argv = []
        for tok in [*tokens, ";"]:
            if tok != ";":
                argv.append(tok)
                continue
            if argv and tuple(argv[:2]) not in NOT_RUN and not any(PLACEHOLDER.search(t) for t in argv):
                if argv[0] == "cosim" and len(argv) > 1:
                    argv = [*argv, *extra.get(argv[1], [])]
                out.append((argv, code))
            argv = []
    return out


ALL_BLOCKS = [b for page in PAGES for b in blocks(page)]


@pytest.fixture()
def workdir(tmp_path):
    scenes = ROOT / "cosim" / "scenes"
    crawler = (scenes / "crawler.toml").read_text(encoding="utf-8")
    (tmp_path / "my_scene.toml").write_text(re.sub(r'(?m)^duration = ".*"$', 'duration = "6 s"', crawler),
                                            encoding="utf-8")
    shutil.copytree(scenes, tmp_path / "cosim" / "scenes")
    shutil.copytree(ROOT / "experiments", tmp_path / "experiments", ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path


def _env() -> dict:
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env.setdefault("MPLBACKEND", "Agg")
    return env


def _runs(block: Block) -> bool:
    if block.notes and block.notes[0].startswith("skip"):
        return False
    if block.kind == "python":
        return block.page.name not in PYTHON_ELSEWHERE
    return bool(commands(block))


RUN_PAGES = sorted({b.page for b in ALL_BLOCKS if _runs(b)})


@pytest.mark.slow
@pytest.mark.parametrize("page", RUN_PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_examples_of_the_page_run_in_order(page, workdir):
    # in the order a reader meets them, in one folder: a later example may use what an earlier one wrote
    env = _env()
    for block in (b for b in ALL_BLOCKS if b.page == page and _runs(b)):
        if block.kind == "python":
            script = workdir / f"example_{block.line}.py"
            script.write_text("\n".join(block.lines) + "\n", encoding="utf-8")
            todo = [([sys.executable, script.name], 0)]
        else:
            todo = commands(block)
        for argv, code in todo:
            proc = subprocess.run(argv, cwd=workdir, env=env, capture_output=True, text=True, timeout=300)
            assert proc.returncode == code, (f"{block.id}: `{shlex.join(argv)}` exited {proc.returncode}, the "
                                             f"text says {code}:\n{proc.stdout[-1500:]}\n{proc.stderr[-3000:]}")


def test_the_examples_are_found():
    # the test above must see the examples (a parser that finds none passes everything)
    runnable = [c for b in ALL_BLOCKS if b.kind in SHELL for c in commands(b)]
    assert len(runnable) >= 20
    typed = {shlex.join(argv[:2]) for argv, _ in runnable}
    assert {"cosim run", "cosim plot", "cosim info", "cosim sweep", "cosim export-fmu"} <= typed
    # every skip says why, and every annotation is used by its block
    for b in ALL_BLOCKS:
        for note in b.notes:
            sub = shlex.split(note)[0]
            if sub == "skip":
                assert len(note.split()) > 2, f"{b.id}: a skip gives its reason"
            else:
                assert any(argv[:2] == ["cosim", sub] for argv, _ in commands(b)), f"{b.id}: {note!r} unused"
    for (page, first), _ in ANNOTATIONS.items():
        assert any(b.page.name == page and b.lines and b.lines[0] == first for b in ALL_BLOCKS), \
            f"ANNOTATIONS: {page} has no block starting {first!r} (move its annotations inline)"


def _block(text: str, tmp_path) -> Block:
    page = tmp_path / "page.md"
    page.write_text(text, encoding="utf-8")
    (b,) = blocks(page)
    return b


def test_the_parser_reads_commands_codes_synopses_and_annotations(tmp_path):
    b = _block('<!-- test: run --set x=1 -->\n```sh\ncosim run a --stats   # a run\n'
               'cosim run nope.toml     # exit 2: no such file\ncosim components; cosim info TYPE\n'
               'cosim plot a.nc \\\n  -o b.svg\nmake run\n# a comment\n```\n', tmp_path)
    assert commands(b) == [(["cosim", "run", "a", "--stats", "--set", "x=1"], 0),
                           (["cosim", "run", "nope.toml", "--set", "x=1"], 2),
                           (["cosim", "components"], 0), (["cosim", "plot", "a.nc", "-o", "b.svg"], 0)]
    console = _block("```console\n$ cosim --version\ncosim 1.0\n```\n", tmp_path)
    assert commands(console) == [(["cosim", "--version"], 0)]

"""A test FMU with a <DefaultExperiment>: the decay model of decay.c (x' = -k x, x = 1 at the start,
k = 2; closed form x(t) = exp(-k (t - t0)) from the start time t0), built by build.py, its model
description given ``<DefaultExperiment startTime stopTime stepSize>`` (FMI 2 and 3 both place it
just before <ModelVariables>)."""

from __future__ import annotations

import zipfile
from pathlib import Path

from fmus import build as fmu_build   # tests/fmus/build.py

START, STOP, STEP = 1.0, 3.0, 0.05   # s


def build(version: int, folder: str | Path, start: float = START, stop: float = STOP, step: float = STEP) -> Path:
    """The decay FMU (FMI ``version``) at ``folder``/decay_de<version>.fmu with that DefaultExperiment."""
    folder = Path(folder)
    plain = fmu_build.build("decay", version, folder / "plain")
    out = folder / f"decay_de{version}.fmu"
    element = f'<DefaultExperiment startTime="{start!r}" stopTime="{stop!r}" stepSize="{step!r}"/>\n  '
    with zipfile.ZipFile(plain) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                assert "<DefaultExperiment" not in text and text.count("<ModelVariables>") == 1
                data = text.replace("<ModelVariables>", element + "<ModelVariables>").encode()
            dst.writestr(item, data)
    return out

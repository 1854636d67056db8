"""The solver ABI's constants, read from their one source, the C header ``native/cosim_model.h``.

Status codes of a session (``COSIM_RUNNING`` ... ``COSIM_INIT_FAILED``), the ABI version and the
consistent-initialisation step scales are ``#define`` lines there; the native driver and the FMU runtime
include the header, the reference backend and the ctypes front read the same lines here. Nothing else
in cosim writes these numbers.
"""

from __future__ import annotations

import re
from pathlib import Path

HEADER = Path(__file__).resolve().parent / "native" / "cosim_model.h"

_DEFINE = re.compile(r"^#define[ \t]+COSIM_([A-Z0-9_]+)[ \t]+(.+?)[ \t]*(?:/\*.*)?$", re.M)


def _defines(text: str) -> dict[str, str]:
    return {m.group(1): m.group(2).strip() for m in _DEFINE.finditer(text)}


def _int(value: str) -> int:
    return int(value.strip("()"))


_D = _defines(HEADER.read_text())

ABI_VERSION = _int(_D["ABI_VERSION"])
#: a session's status codes, by name (negative values besides these are IDA's own flags)
STATUS = {name: _int(_D[name]) for name in ("RUNNING", "FINISHED", "CHATTER", "EVENT_LOG_FULL", "BLOCK_FAILED",
                                            "BAD_INPUT", "NO_MEMORY", "INIT_FAILED")}
RUNNING, FINISHED, CHATTER = STATUS["RUNNING"], STATUS["FINISHED"], STATUS["CHATTER"]
EVENT_LOG_FULL, BLOCK_FAILED = STATUS["EVENT_LOG_FULL"], STATUS["BLOCK_FAILED"]
BAD_INPUT, NO_MEMORY, INIT_FAILED = STATUS["BAD_INPUT"], STATUS["NO_MEMORY"], STATUS["INIT_FAILED"]
#: IDACalcIC's fictitious step, as is, then longer, then shorter
IC_STEP_SCALES = tuple(float(x) for x in _D["IC_STEP_SCALES"].strip("{}").split(","))
if len(IC_STEP_SCALES) != _int(_D["IC_STEP_COUNT"]):
    raise ImportError(f"{HEADER}: COSIM_IC_STEP_SCALES and COSIM_IC_STEP_COUNT disagree")

"""An FMU's native code in a worker process (isolation.c): a crash, abort(), exit or hang of the FMU
ends the run with a message naming the FMU and the FMI call instead of killing cosim.

The parent extracts the FMU (its own temporary folder, removed with the instance), starts
``python -m cosim.fmi.importer.worker`` with a shared memory segment (memfd) and two pipes, and
hands it the layout; the worker loads and instantiates the FMU (fmpy), builds its me_block and its
FmpyBlock, and answers one command per block call: the native backend's driver calls the proxy
cosim_block of isolation.c (C, one pipe round trip per call), the reference backend's
:class:`PythonProxy` the same proxy with the Python path flag (the worker's FmpyBlock answers).
"""

from __future__ import annotations

import ctypes
import functools
import math
import os
import pickle
import select
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np

from cosim.core.errors import SolverError
from cosim.fmi.importer import native
from cosim.fmi.importer.archive import FmuError
from cosim.fmi.importer.fmpy_block import FmpyBlock, instantiate
from cosim.solver import blocks
from cosim.solver.blocks import BlockTerminate

C_RESIDUAL, C_JACOBIAN, C_EVENTS, C_UPDATE, C_NEXT, C_START = 1, 2, 3, 4, 5, 6
R_NO_JACOBIAN = 3
SETUP_SECONDS = 120.0   # loading and instantiating an FMU: beyond this it is hung


class FmuCrash(SolverError):
    """The FMU's code crashed, exited or hung in its worker (a solver failure: exit code 3)."""


@functools.lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """isolation.c, compiled once (cached like the adapter)."""
    so = native.compiled("cosim_fmu_isolation", native.HERE / "isolation.c", [native.NATIVE / "cosim_model.h"],
                         [native.NATIVE])
    lib = ctypes.CDLL(str(so))
    P, I = ctypes.c_void_p, ctypes.c_int
    lib.cosim_iso_size.restype = ctypes.c_size_t
    lib.cosim_iso_size.argtypes = [I, I]
    lib.cosim_iso_map.restype = P
    lib.cosim_iso_map.argtypes = [I, ctypes.c_size_t]
    lib.cosim_iso_proxy.restype = P
    lib.cosim_iso_proxy.argtypes = [P, ctypes.c_size_t, I, I, I, I, I, I, I, ctypes.c_char_p, P, I]
    lib.cosim_iso_call.argtypes = [P, I, I, ctypes.c_double, ctypes.c_double, P, P, P, P]
    lib.cosim_iso_serve.argtypes = [P, P, I, I, P]
    lib.cosim_iso_guard.argtypes = [ctypes.c_char_p, I]
    lib.cosim_iso_trace.restype = P
    lib.cosim_iso_trace.argtypes = [P]
    return lib


# -- limits: --max-wall and Ctrl-C reach a call that hangs ------------------------------------------

_wakeup: list = []   # (read fd, write fd, the previous wakeup fd) while a run solves


def _limits(deadline: float | None) -> None:
    """cosim.solver.blocks' hook: the run's deadline (time.monotonic) and, in the main thread,
    Python's signal wakeup fd, which the C handler writes to even while C code runs."""
    if not _loaded():
        return
    lib = library()
    ctypes.c_double.in_dll(lib, "cosim_iso_deadline").value = math.inf if deadline is None else deadline
    if deadline is not None and not _wakeup and threading.current_thread() is threading.main_thread():
        r, w = os.pipe()
        os.set_blocking(r, False)
        os.set_blocking(w, False)
        _wakeup.append((r, w, signal.set_wakeup_fd(w, warn_on_full_buffer=False)))
        ctypes.c_int.in_dll(lib, "cosim_iso_wakeup_fd").value = r
    elif deadline is None and _wakeup:
        r, w, old = _wakeup.pop()
        ctypes.c_int.in_dll(lib, "cosim_iso_wakeup_fd").value = -1
        signal.set_wakeup_fd(old)
        os.close(r)
        os.close(w)


def _loaded() -> bool:
    return library.cache_info().currsize > 0


blocks.LIMIT_HOOKS.append(_limits)


# -- the parent side ---------------------------------------------------------------------------------

class Worker:
    """One FMU instance in its worker process; ``struct_address`` is the proxy cosim_block."""

    def __init__(self, setup: dict, n_dep: int, n_out: int, label: str, folder: str):
        lib = library()
        self.label, self.folder = label, folder
        self.size = lib.cosim_iso_size(n_dep, n_out)
        fd = os.memfd_create("cosim-fmu", 0)
        os.ftruncate(fd, self.size)
        cmd_r, cmd_w = os.pipe()
        resp_r, resp_w = os.pipe()
        self.shm = lib.cosim_iso_map(fd, self.size)
        shm_hdr = _header(self.shm)
        shm_hdr.n_dep, shm_hdr.n_out = n_dep, n_out
        try:
            self.proc = subprocess.Popen([sys.executable, "-m", "cosim.fmi.importer.worker", str(fd), str(cmd_r),
                                          str(resp_w), str(os.getpid())], stdin=subprocess.PIPE,
                                         pass_fds=(fd, cmd_r, resp_w), close_fds=True)
        finally:
            for f in (fd, cmd_r, resp_w):
                os.close(f)
        self.cmd_w, self.resp_r = cmd_w, resp_r
        try:
            self.reply = self._setup(setup)
        except BaseException:   # a refusal, a crash, or Ctrl-C while the FMU loads: no worker left behind
            if self.proc.poll() is None:
                self.proc.kill()
            self.close()
            raise

    def _setup(self, setup: dict) -> dict:
        """Hand the worker its FMU; its reply (sizes, flags), or FmuCrash / FmuError."""
        try:
            self.proc.stdin.write(pickle.dumps(setup))
            self.proc.stdin.close()
        except OSError:
            pass
        end = time.monotonic() + SETUP_SECONDS
        while True:
            ready, _, _ = select.select([self.resp_r], [], [], max(0.0, min(0.5, end - time.monotonic())))
            if ready:
                got = os.read(self.resp_r, 1)
                break
            if time.monotonic() > end:
                got = b""
                self.proc.kill()
                break
        hdr = _header(self.shm)
        text = ctypes.string_at(self.shm + library().cosim_iso_message_offset()).decode("utf-8", "replace")
        if got:
            reply = pickle.loads(bytes.fromhex(text))
            if "error" in reply:
                self.close()
                raise FmuError(reply["error"])
            return reply
        call = hdr.pytrace.decode("utf-8", "replace") or "setting up the FMU"
        self.proc.wait()
        status = _status(self.proc.returncode, time.monotonic() > end)
        self.close()
        raise FmuCrash(f"{self.label} {status} in {call}, before the run started")

    def proxy(self, n_rows: int, n_dep: int, version: int):
        """The proxy cosim_block's address (the driver calls it; its free() asks the worker to quit)."""
        r = self.reply
        self._names = [n.encode() for n in native.call_names(version)]
        self._c_names = (ctypes.c_char_p * len(self._names))(*self._names)
        ptr = library().cosim_iso_proxy(self.shm, self.size, self.cmd_w, self.resp_r, self.proc.pid, n_rows, n_dep,
                                        r["n_ev"], r["flags"], self.label.encode(), ctypes.addressof(self._c_names),
                                        len(self._names))
        if not ptr:
            raise FmuError(f"{self.label}: cannot create the worker's proxy block")
        self.cmd_w = self.resp_r = -1   # the proxy owns them now
        self.shm = None
        return ptr

    def close(self) -> None:
        """Wait for the worker to quit (kill it after 1 s) and close what the proxy does not own."""
        for f in (self.cmd_w, self.resp_r):
            if f >= 0:
                os.close(f)
        self.cmd_w = self.resp_r = -1
        try:
            self.proc.wait(timeout=1.0)   # told to quit by the proxy's free(), or gone
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        except ChildProcessError:   # reaped by the proxy after a crash
            pass


class _Header(ctypes.Structure):
    _fields_ = [("t", ctypes.c_double), ("cj", ctypes.c_double), ("ret", ctypes.c_double),
                ("cmd", ctypes.c_int), ("path", ctypes.c_int), ("rc", ctypes.c_int), ("changed", ctypes.c_int),
                ("trace", ctypes.c_int), ("n_dep", ctypes.c_int), ("n_rows", ctypes.c_int), ("n_out", ctypes.c_int),
                ("pytrace", ctypes.c_char * 64)]


def _header(address: int) -> _Header:
    return _Header.from_address(address)


def _status(code: int | None, hung: bool) -> str:
    if hung:
        return f"was killed: no answer within {SETUP_SECONDS:g} s"
    if code is not None and code < 0:
        return f"crashed ({signal.Signals(-code).name}, signal {-code})"
    return f"exited (status {code})"


class PythonProxy:
    """The reference backend's twin of the proxy: the worker answers with its FmpyBlock."""

    def __init__(self, struct, layout, n_rows: int, n_dep: int, n_ev: int):
        self.s, self.nr, self.nd, self.nev = struct, n_rows, n_dep, n_ev
        self.L = layout   # as FmpyBlock's
        self.lib = library()

    def _call(self, cmd, t, x, xp=None, cj=0.0, n_out=0):
        x = np.ascontiguousarray(x, float) if x is not None else None
        xp = np.ascontiguousarray(xp, float) if xp is not None else None
        out = np.empty(max(n_out, 1))
        changed = ctypes.c_int(0)
        rc = self.lib.cosim_iso_call(self.s.self, 1, cmd, t, cj, None if x is None else x.ctypes.data,
                                     None if xp is None else xp.ctypes.data, out.ctypes.data, ctypes.byref(changed))
        return rc, out[:n_out], x, changed.value

    def _message(self) -> str:
        return ctypes.cast(self.s.message, ctypes.CFUNCTYPE(ctypes.c_char_p, ctypes.c_void_p))(self.s.self).decode(
            "utf-8", "replace")

    def _check(self, rc):
        if rc == blocks.BLOCK_TERMINATE:
            raise BlockTerminate(self._message())
        if rc not in (0, R_NO_JACOBIAN):
            raise FmuError(self._message())

    def residual(self, t, x, xp):
        rc, out, _, _ = self._call(C_RESIDUAL, t, x, xp, n_out=self.nr)
        self._check(rc)
        return out

    def jacobian(self, t, x, xp, cj):
        rc, out, _, _ = self._call(C_JACOBIAN, t, x, xp, cj, n_out=self.nr * self.nd)
        self._check(rc)
        return None if rc == R_NO_JACOBIAN else out.reshape((self.nr, self.nd), order="F")

    def events(self, t, x, xp):
        rc, out, _, _ = self._call(C_EVENTS, t, x, xp, n_out=self.nev)
        self._check(rc)
        return out

    def _update(self, cmd, t, x):
        rc, _, xs, changed = self._call(cmd, t, x)
        if changed:
            x[:] = xs
        if rc == blocks.BLOCK_TERMINATE:
            raise BlockTerminate(self._message())
        self._check(rc)
        return bool(changed)

    def event_update(self, t, x) -> bool:
        return self._update(C_UPDATE, t, x)

    def start(self, t0, x) -> bool:
        return self._update(C_START, t0, x)

    def next_time(self, t) -> float:
        rc, out, _, _ = self._call(C_NEXT, t, None, n_out=1)
        return float(out[0]) if rc == 0 else math.inf


# -- the worker side ---------------------------------------------------------------------------------

def _traced(fmu, hdr: _Header) -> None:
    """Every FMI function of the fmpy object notes its name in the shared header before it runs."""
    for name in dir(fmu):
        if name.startswith(("fmi2", "fmi3")) and callable(getattr(fmu, name, None)):
            fn = getattr(fmu, name)

            def wrapped(*args, _fn=fn, _name=name.encode()[:63]):
                hdr.trace, hdr.pytrace = -2, _name
                return _fn(*args)
            setattr(fmu, name, wrapped)


def _serve(argv: list[str]) -> int:
    """The worker's main: set up the FMU from the parent's pickled settings, then answer calls."""
    fd, cmd_r, resp_w, parent = (int(a) for a in argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent decides (Ctrl-C reaches the whole group)
    setup = pickle.loads(sys.stdin.buffer.read())
    lib = library()
    size = os.fstat(fd).st_size
    shm = lib.cosim_iso_map(fd, size)
    hdr = _header(shm)
    if not lib.cosim_iso_guard(setup["folder"].encode(), parent):   # the parent is gone already
        shutil.rmtree(setup["folder"], ignore_errors=True)
        return 1
    reply, state = _build(setup, hdr, lib, shm)
    msg = pickle.dumps(reply).hex().encode()
    if len(msg) >= 4095:
        msg = pickle.dumps({"error": str(reply.get("error", "setup reply too long"))[:1500]}).hex().encode()
    ctypes.memmove(shm + lib.cosim_iso_message_offset(), msg + b"\0", len(msg) + 1)
    os.write(resp_w, b"\1")
    if "error" in reply:
        return 0
    callback = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int)(functools.partial(_python_call, state, hdr, shm, lib))
    lib.cosim_iso_serve(state["struct"], shm, cmd_r, resp_w, ctypes.cast(callback, ctypes.c_void_p))
    if os.getppid() != parent:   # the parent died (its pipe closed): nobody else removes the folder
        shutil.rmtree(setup["folder"], ignore_errors=True)
    return 0


def _build(setup: dict, hdr: _Header, lib, shm):
    """Instantiate the FMU and its two blocks; (reply for the parent, what the server needs)."""
    def note(call):
        hdr.trace, hdr.pytrace = -2, call.encode()[:63]
    try:
        fmu = instantiate(setup["instance"], note)
    except FmuError as exc:
        return {"error": str(exc)}, None
    _traced(fmu, hdr)
    keep: dict = {}
    L, version = setup["layout"], setup["version"]
    try:
        ptr = native.create(L, fmu, version, keep, trace=lib.cosim_iso_trace(shm))
    except FmuError as exc:
        return {"error": str(exc)}, None
    struct = ctypes.cast(ptr, ctypes.POINTER(blocks._Block)).contents
    py = FmpyBlock(fmu, L, version)
    flags = (1 * bool(struct.jacobian) | 2 * bool(struct.events) | 4 * bool(struct.next_time)
             | 8 * bool(struct.start) | 16 * bool(struct.quiet_next_time))
    hdr.trace = -1
    return ({"n_ev": int(struct.n_ev), "flags": flags}, {"struct": ptr, "python": py, "fmu": fmu, "keep": keep})


def _python_call(state, hdr: _Header, shm: int, lib, cmd: int) -> int:
    """One command of the reference path, answered by the FmpyBlock on views of the shared memory."""
    nd = hdr.n_dep
    base = shm + lib.cosim_iso_data_offset()
    x = np.ctypeslib.as_array((ctypes.c_double * max(nd, 1)).from_address(base))[:nd]
    xp = np.ctypeslib.as_array((ctypes.c_double * max(nd, 1)).from_address(base + 8 * nd))[:nd]
    out = np.ctypeslib.as_array((ctypes.c_double * max(hdr.n_out, 1)).from_address(base + 16 * nd))
    py = state["python"]
    xs = x.copy()
    try:
        if cmd == C_RESIDUAL:
            r = np.asarray(py.residual(hdr.t, x.copy(), xp.copy()), float)
            out[:len(r)] = r
        elif cmd == C_JACOBIAN:
            J = py.jacobian(hdr.t, x.copy(), xp.copy(), hdr.cj)
            if J is None:
                return R_NO_JACOBIAN
            J = np.asarray(J, float).ravel(order="F")
            out[:len(J)] = J
        elif cmd == C_EVENTS:
            g = np.asarray(py.events(hdr.t, x.copy(), xp.copy()), float)
            out[:len(g)] = g
        elif cmd in (C_UPDATE, C_START):
            hdr.changed = int(bool((py.event_update if cmd == C_UPDATE else py.start)(hdr.t, xs)))
            x[:] = xs
        elif cmd == C_NEXT:
            hdr.ret = float(py.next_time(hdr.t))
        return 0
    except BlockTerminate as exc:   # raised by event_update after it updated xs
        _put_message(lib, shm, str(exc))
        hdr.changed = 1
        x[:] = xs
        return blocks.BLOCK_TERMINATE
    except Exception as exc:
        _put_message(lib, shm, f"{exc}")
        return 1


def _put_message(lib, shm: int, text: str) -> None:
    data = text.encode("utf-8", "replace")[:4000] + b"\0"
    ctypes.memmove(shm + lib.cosim_iso_message_offset(), data, len(data))


if __name__ == "__main__":
    sys.exit(_serve(sys.argv[1:]))

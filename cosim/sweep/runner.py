"""Running a sweep: its cases in batches on Dask (a LocalCluster, or an existing scheduler), each
worker keeping the assembled models of the groups it has seen; finished cases go to the store at
once, and the results Dataset is written at the end."""

from __future__ import annotations

import collections
import importlib
import json
import logging
import math
import os
import pickle
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from cosim.core.version import __version__
from cosim.analysis import metrics as metric_registry
from cosim.compiler.assembly import assemble
from cosim.core.errors import CosimError, SceneError
from cosim.io import results as results_io
from cosim.io import scene as scene_io
from cosim.io.files import atomic_write, check_target
from cosim.solver.simulate import run
from cosim.sweep.cases import Case, digest
from cosim.sweep.dataset import to_dataset
from cosim.sweep.store import Store, complete, publish_file, remove_stale, series_dir, store_dir

__all__ = ["SweepRun", "run_sweep", "run_cases", "run_case", "payloads", "request_stop"]


_SYSTEMS: "collections.OrderedDict[str, object]" = collections.OrderedDict()   # per process: group -> System
_MAX_SYSTEMS = 32


def _system(group: str, scene, bind: tuple[str, ...]):
    """The group's assembled model (built once per process), rebound to this case's values."""
    system = _SYSTEMS.get(group)
    if system is None:
        system = assemble(scene.components, scene.connections)
        _SYSTEMS[group] = system
        while len(_SYSTEMS) > _MAX_SYSTEMS:
            _SYSTEMS.popitem(last=False)
        return system
    _SYSTEMS.move_to_end(group)
    comps = {c.name: c for c in scene.components}
    return system.bind({k: getattr(comps[k.split(".")[0]].params, k.split(".", 1)[1]) for k in bind})


def run_cases(payload: dict) -> list[dict]:
    """Run a batch of cases (a Dask task; also callable directly): one record per case. Never
    raises for a case: an invalid scene is 'refused', a failed run 'failed', with the message."""
    for module in payload.get("imports", ()):
        importlib.import_module(module)
    return [run_case(case, payload) for case in payload["cases"]]


def _run_packed(packed: bytes) -> list[dict]:
    """run_cases on a pickled payload: Dask hands bytes over as they are, where it would walk every
    element of a nested payload looking for task references (11 000 calls for 200 cases)."""
    return run_cases(pickle.loads(packed))


_PARSED: dict = {}   # per process: the parsed metrics per (specs, components)


def _parsed_metrics(specs, scene):
    key = (tuple(specs), tuple((c.name, c.type_name) for c in scene.components))
    parsed = _PARSED.get(key)
    if parsed is None:
        parsed = _PARSED[key] = [metric_registry.parse(s, scene) for s in specs]
    return parsed


def run_case(case: dict, payload: dict) -> dict:
    t0 = time.perf_counter()
    rec = {"hash": case["hash"], "status": "ok", "error": "", "metrics": {}, "units": {}, "notes": {},
           "warnings": [], "steps": -1, "solve_time": math.nan, "series": "", "cosim": __version__,
           "host": os.uname().nodename, "pid": os.getpid(), "started": time.time()}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            scene = scene_io.loads("", case["scene"], source=payload["name"])
        except SceneError as exc:
            rec.update(status="refused", error=str(exc))
        else:
            try:
                system = _system(case["group"], scene, case["bind"])
                result = run(scene, system=system, record=payload["record"])
                stats = result.attrs["stats"]
                rec.update(steps=int(stats["steps"]), solve_time=float(stats["solve_time"]),
                           backend=str(stats.get("backend", "")))
                parsed = _parsed_metrics(payload["metrics"], scene)
                rec["metrics"], rec["units"], rec["notes"] = metric_registry.evaluate(parsed, result, scene)
                if payload.get("series_dir"):
                    rec["series"] = _write_series(result, case, payload["series_dir"])
            except CosimError as exc:
                rec.update(status="failed", error=str(exc))
            except Exception as exc:   # a case must never stop the others: record what happened
                rec.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    rec["warnings"] = [str(w.message) for w in caught]
    rec["wall_time"] = time.perf_counter() - t0
    return rec


def _write_series(result, case, folder) -> str:
    ds = results_io.to_dataset(result)
    coords = {name: value for name, value in case["coords"].items() if not isinstance(value, (list, dict))}
    ds = ds.assign_coords(case_hash=case["hash"], **coords)
    name = f"{case['hash']}.nc"
    publish_file(Path(folder) / name, write=lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))
    return name


# -- execution on Dask ------------------------------------------------------------------------------

@dataclass
class SweepRun:
    output: Path
    records: dict            # hash -> record
    computed: int            # cases run now
    reused: int              # cases taken from the store
    workers: int
    cluster: str
    wall_time: float
    timings: dict = field(default_factory=dict)   # s: start (cluster or connection), compute, write
    dataset: object = None

    def count(self, status: str) -> int:
        return sum(1 for r in self.records.values() if r["status"] == status)


def run_sweep(sw, output: str | os.PathLike, *, scheduler: str | None = None, workers: int | None = None,
              batch: int | None = None, resume: bool = True, progress=None, timeout: float = 30.0) -> SweepRun:
    """Run the sweep's missing cases on Dask and write the results Dataset to ``output`` (netCDF,
    atomically). ``scheduler``: the address of an existing scheduler (``tcp://host:8786``); else a
    ``LocalCluster`` of ``workers`` processes (default: all cores). ``progress(done, total)`` is
    called as cases finish. Ctrl-C stops it; every case finished before is kept in the store."""
    t0 = time.perf_counter()
    output = check_target(output, "sweep results")
    store = Store(store_dir(output))
    series = series_dir(output) if sw.series is not None else None
    for folder in (store.folder, series):
        if folder is not None:
            if folder.exists() and not folder.is_dir():
                raise CosimError(f"cannot keep the sweep's cases in {folder}: it exists and is not a folder")
            folder.mkdir(parents=True, exist_ok=True)
            remove_stale(folder)
    records: dict[str, dict] = {}
    todo: dict[str, Case] = {}
    for case in sw.cases:
        if case.hash in records or case.hash in todo:
            continue
        rec = store.get(case.hash) if resume else None
        if complete(rec, sw, series):
            records[case.hash] = rec
        else:
            todo[case.hash] = case
    reused = len(records)
    n_workers, cluster_text = 0, "none (every case from the store)"
    timings = {"start": 0.0, "compute": 0.0}
    if todo:
        def keep(rec):
            if rec.get("cosim") != __version__ and rec["status"] != "lost":   # a worker of another version
                rec = {**rec, "status": "lost", "error": f"the worker runs cosim {rec.get('cosim')}, this client "
                       f"{__version__}: install the same version on every worker"}
            records[rec["hash"]] = rec
            if rec["status"] != "lost":
                store.put(rec)
            if progress is not None:
                progress(len(records) - reused, len(todo))
        n_workers, cluster_text = _execute(sw, list(todo.values()), keep, scheduler, workers, batch, series,
                                           timeout, timings)
    t_write = time.perf_counter()
    out = SweepRun(output, records, computed=len(todo), reused=reused, workers=n_workers, cluster=cluster_text,
                   wall_time=t_write - t0, timings=timings)
    ds = to_dataset(sw, records, out)
    atomic_write(output, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))
    if series is not None:
        index = {"files": [records[c.hash]["series"] for c in sw.cases if records[c.hash].get("series")],
                 "concat_dim": "case", "results": output.name}
        text = json.dumps(index, indent=1)
        atomic_write(series / "index.json", lambda tmp: Path(tmp).write_text(text))
    timings["write"] = time.perf_counter() - t_write
    out.wall_time = time.perf_counter() - t0
    out.dataset = ds
    return out


def payloads(sw, cases: list[Case], batch: int, series: Path | None) -> list[dict]:
    cases = sorted(cases, key=lambda c: c.group)     # one group per batch where possible
    common = {"name": sw.name, "metrics": list(sw.metric_specs), "record": list(sw.record) or ["\0"],
              "imports": list(sw.imports), "series_dir": str(series.resolve()) if series is not None else ""}
    out = []
    for k in range(0, len(cases), batch):
        chunk = [{"hash": c.hash, "scene": c.scene, "group": c.group, "bind": c.bind, "coords": c.coords}
                 for c in cases[k:k + batch]]
        out.append({**common, "cases": chunk})
    return out


def _execute(sw, cases, keep, scheduler, workers, batch, series, timeout, timings) -> tuple[int, str]:
    """Run ``cases`` on Dask, handing each record to ``keep`` as it arrives; (worker threads, cluster text)."""
    t0 = time.perf_counter()
    client, cluster, n, text = _connect(scheduler, workers, timeout)
    t1 = time.perf_counter()
    timings["start"] = t1 - t0
    try:
        size = batch or max(1, min(25, math.ceil(len(cases) / (8 * max(n, 1)))))
        try:
            _gather(client, payloads(sw, cases, size, series), keep)
        finally:
            timings["compute"] = time.perf_counter() - t1
    finally:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            client.close(timeout=timeout)
            if cluster is not None:
                cluster.close(timeout=timeout)
    return n, text


def _connect(scheduler, workers, timeout):
    """(client, LocalCluster or None, worker threads, what it is) for a scheduler address or a local cluster."""
    from distributed import Client, LocalCluster   # heavy: loaded when a sweep runs
    if scheduler:
        try:
            client = Client(scheduler, timeout=f"{timeout}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise CosimError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        n = sum(client.nthreads().values())
        if n == 0:
            try:
                client.wait_for_workers(1, timeout=timeout)
            except (OSError, TimeoutError) as exc:
                client.close(timeout=timeout)
                raise CosimError(f"the Dask scheduler at {scheduler} has no workers ({exc}); start some with "
                                 f"'dask worker {scheduler} --nthreads 1'") from None
            n = sum(client.nthreads().values())
        return client, None, n, f"scheduler {scheduler} ({n} worker thread{'s' if n > 1 else ''})"
    n = workers or os.cpu_count() or 1
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise CosimError(f"--workers {workers!r}: expected a positive number of worker processes")
    import dask   # heavy, as distributed
    with dask.config.set({"distributed.worker.profile.enabled": False}):   # its sampler takes the GIL every 10 ms
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR)
    return Client(cluster), cluster, n, f"LocalCluster ({n} worker process{'es' if n > 1 else ''})"


def _gather(client, batches: list[dict], keep) -> None:
    """Submit every batch and keep its records as they arrive; a task whose result is lost is
    resubmitted (up to _RETRIES times), then its cases are recorded as lost."""
    from distributed import as_completed   # heavy: loaded when a sweep runs
    token = digest([time.time_ns(), os.getpid()])[:8]
    futures = {client.submit(_run_packed, pickle.dumps(p), key=f"cosim-sweep-{token}-{k}", pure=False): (p, 0)
               for k, p in enumerate(batches)}
    _stop.clear()
    _running.set()
    try:
        pending = as_completed(list(futures))
        for fut in _arrivals(pending):
            payload, attempt = futures.pop(fut)
            try:
                recs = fut.result()
            except Exception as exc:   # the task was lost (its worker died too often) or its transfer failed
                fut.release()
                if attempt < _RETRIES:    # nothing of it was stored: run it again
                    again = client.submit(_run_packed, pickle.dumps(payload), key=f"cosim-sweep-{token}-r{attempt + 1}-"
                                          f"{digest([c['hash'] for c in payload['cases']])[:8]}", pure=False)
                    futures[again] = (payload, attempt + 1)
                    pending.add(again)
                    continue
                recs = [_lost(c, exc) for c in payload["cases"]]
            fut.release()
            for rec in recs:
                keep(rec)
    finally:
        _running.clear()
        if futures:
            client.cancel(list(futures))


_stop = threading.Event()       # set by request_stop(): the sweep stops after the results in hand
_running = threading.Event()


def request_stop() -> bool:
    """Ask the sweep in progress to stop, as Ctrl-C would, between two results (what the CLI's signal
    handlers call: no KeyboardInterrupt lands inside Dask's own event-loop calls). False if none runs."""
    if not _running.is_set():
        return False
    _stop.set()
    return True


def _arrivals(pending):
    """The futures of ``pending`` (distributed.as_completed) as they finish, polling so that a stop
    request is seen within 10 ms; a stop raises KeyboardInterrupt here, in this module's code."""
    while not pending.is_empty():
        if _stop.is_set():
            raise KeyboardInterrupt
        ready = pending.next_batch(block=False)
        if not ready:
            time.sleep(0.005)
        yield from ready
    if _stop.is_set():
        raise KeyboardInterrupt


_RETRIES = 2   # resubmissions of a task whose result did not arrive (beyond Dask's own reruns after a lost worker)


def _lost(case: dict, exc: Exception) -> dict:
    return {"hash": case["hash"], "status": "lost", "error": f"the case's task failed: {type(exc).__name__}: {exc}",
            "metrics": {}, "units": {}, "notes": {}, "warnings": [], "steps": -1, "solve_time": math.nan,
            "wall_time": math.nan, "series": "", "cosim": __version__}

"""Record golden fingerprints of the current code's results (tests/golden/golden.json).

Black-box only: every case runs the ``cosim`` CLI (``python -m cosim ...``), an experiment script
(``python experiments/X.py --out TMP ...``) or an exported FMU under fmpy (in a subprocess: this file's
``fmpy-sim`` subcommand). Nothing here imports cosim, so the fingerprints survive a refactor that moves
its modules; tests/test_golden.py replays every case and compares to the bit.

    COSIM_CACHE_DIR=.cache python tests/golden/record.py [--only NAME ...]

Each case runs twice; only fingerprints identical across the two runs are kept (the others are
listed under "nondeterministic" in the JSON and printed).

Skipped experiments (not recorded):
  * experiments/ramp_scenes.py: a library of scene text shared by other experiments, not a script.
  (trajectories.py, sweep_oscillator.py and sweep_sensitivity.py have no flag to shorten them but run in
  under 15 s here, so they are recorded in full; the sweeps with --workers 1.)
"""

from __future__ import annotations

import argparse
import glob
import hashlib
import json
import os
import platform
import re
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
GOLDEN = HERE / "golden.json"

# ---------------------------------------------------------------------------------------------------
# the cases: argv templates with placeholders {python} (the interpreter), {tmp} (the case's temporary
# folder), {record} (this file); every command runs in the repository root

SCENE_HORIZONS = {   # bundled scene -> (duration native, duration reference) in s (TOML floats)
    "oscillator": (10.0, 10.0),             # covers the first valve openings (period ~ 4 s)
    "crawler": (3.0, 3.0),                  # two valve events
    "lce_kinetics": (260.0, 260.0),         # covers the lamps switching off at 240 s
    "oscillator_benchmark": (3.0, 3.0),     # one full valve cycle (period 1.39 s)
    "phototaxis": (3.0, 3.0),               # two valve events
    "phototaxis_stroke": (4.0, 4.0),        # one stroke period (3 s)
}

#: experiment -> (extra args, how to fingerprint: "nc" (its .nc files) or "stdout" (its printed numbers))
EXPERIMENTS = {
    "actuator_extension": ([], "nc"),
    "bending_vs_pressure": (["--quick"], "nc"),
    "crawl_straight": (["--cycles", "3"], "nc"),     # 2 cycles are too few for its metrics
    "fmu_valve": (["--duration", "8"], "stdout"),
    "kirigami_steering": (["--max-force", "0.05"], "nc"),
    "kirigami_tensile": (["--points", "11", "--max-force", "0.1"], "nc"),
    "lce_kinetics": ([], "nc"),
    "pressure_oscillation": (["--duration", "10"], "nc"),
    "repeatability": (["--runs", "2"], "nc"),
    "strip_length": ([], "nc"),
    "truth_tables": (["--gates", "OR"], "nc"),
    # no flag to shorten these; each takes < 15 s in full (measured 14.6, 6.8, 7.8 s)
    "trajectories": ([], "nc"),
    "sweep_oscillator": (["--workers", "1"], "nc"),
    "sweep_sensitivity": (["--workers", "1"], "nc"),
}

SKIPPED = {
    "ramp_scenes": "a library module (scene text for other experiments), not a script",
}

#: FMU cases: (scene, FMI version, stop time s, output grid s)
FMUS = [("oscillator_benchmark", 3, 3.0, 0.01), ("oscillator_benchmark", 2, 3.0, 0.01),
        ("oscillator", 3, 10.0, 0.01)]

# numeric attributes left out: wall clocks, the compile cache, anything about dates, hosts and paths
ATTR_EXCLUDE = re.compile(r"wall|elapsed|cpu|clock|assembly_time|solve_time|record_time|build_time|"
                          r"compile_time|cache|date|host|path|pid|stamp|created|seconds|runtime|duration_s",
                          re.IGNORECASE)
# printed numbers left out (stdout cases): lines about timings
STDOUT_DROP_LINE = re.compile(r"wall time|wrote |elapsed", re.IGNORECASE)


def cases() -> list[dict]:
    out = []
    for scene, (d_native, d_ref) in SCENE_HORIZONS.items():
        for backend, d in (("native", d_native), ("reference", d_ref)):
            out.append({"name": f"scene-{scene}-{backend}",
                        "steps": [["{python}", "-m", "cosim", "run", scene, "-o", "{tmp}/out.nc", "--no-plot",
                                   "--backend", backend, "--set", f"experiment.duration={d!r}"]],
                        "outputs": ["out.nc"], "stdout": False})
    for name, (args, how) in EXPERIMENTS.items():
        out.append({"name": f"experiment-{name}",
                    "steps": [["{python}", f"experiments/{name}.py", "--out", "{tmp}", *args]],
                    "outputs": "*.nc" if how == "nc" else [], "stdout": how == "stdout",
                    # fmu_valve: the table's last column is a wall time
                    "stdout_drop_last_column": name == "fmu_valve"})
    for scene, version, stop, h in FMUS:
        steps = [["{python}", "-m", "cosim", "export-fmu", scene, "-o", "{tmp}/model.fmu",
                  "--fmi-version", str(version)]]
        for kind, tag in (("ModelExchange", "me"), ("CoSimulation", "cs")):
            steps.append(["{python}", "{record}", "fmpy-sim", "{tmp}/model.fmu", "--fmi-type", kind,
                          "--stop-time", repr(stop), "--output-interval", repr(h), "--out", f"{{tmp}}/{tag}.npz"])
        out.append({"name": f"fmu-{scene}-fmi{version}", "steps": steps, "outputs": ["me.npz", "cs.npz"],
                    "stdout": False})
    return out


# ---------------------------------------------------------------------------------------------------
# running and fingerprinting

def machine_signature() -> dict:
    from importlib.metadata import version
    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"machine": platform.machine(), "libc": list(platform.libc_ver()), "cpu": cpu,
            "numpy": np.__version__, "sksundae": version("scikit-sundae")}


def subprocess_env() -> dict:
    env = os.environ.copy()
    env.setdefault("COSIM_CACHE_DIR", str(REPO / ".cache"))
    env["MPLBACKEND"] = "Agg"
    env["PYTHONHASHSEED"] = "0"
    return env


def expand(argv: list[str], tmp: Path) -> list[str]:
    sub = {"{python}": sys.executable, "{record}": str(Path(__file__).resolve())}
    res = []
    for a in argv:
        for k, v in sub.items():
            a = a.replace(k, v)
        res.append(a.replace("{tmp}", str(tmp)))
    return res


def command_line(case: dict) -> str:
    """The case's commands as one shell-like line (for messages)."""
    return " && ".join(shlex.join(s) for s in case["steps"])


def run_case(case: dict, tmp: Path, timeout: float = 600) -> tuple[dict, float, str]:
    """Run a case in ``tmp``: (fingerprints {file: {...}}, wall seconds, stdout of the last step)."""
    tmp.mkdir(parents=True, exist_ok=True)
    env = subprocess_env()
    t0 = time.perf_counter()
    stdout = ""
    for step in case["steps"]:
        argv = expand(step, tmp)
        p = subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)
        if p.returncode != 0:
            raise RuntimeError(f"{shlex.join(argv)} failed ({p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
        stdout = p.stdout
    wall = time.perf_counter() - t0
    return fingerprint_outputs(case, tmp, stdout), wall, stdout


def output_files(case: dict, tmp: Path) -> list[str]:
    outs = case["outputs"]
    if isinstance(outs, str):
        return sorted(str(Path(p).relative_to(tmp)) for p in glob.glob(str(tmp / "**" / outs), recursive=True))
    return list(outs)


def fingerprint_outputs(case: dict, tmp: Path, stdout: str) -> dict:
    files = {}
    for rel in output_files(case, tmp):
        path = tmp / rel
        files[rel] = fingerprint_npz(path) if rel.endswith(".npz") else fingerprint_nc(path)
    if case.get("stdout"):
        files["<stdout>"] = {"vars": {"numbers": fingerprint_array(
            stdout_numbers(stdout, case.get("stdout_drop_last_column", False)))}, "attrs": {}}
    return files


NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?|[-+]?\bnan\b|[-+]?\binf\b", re.IGNORECASE)


def stdout_numbers(text: str, drop_last_column: bool) -> np.ndarray:
    nums = []
    for line in text.splitlines():
        if STDOUT_DROP_LINE.search(line):
            continue
        if drop_last_column and line.strip().startswith("|"):
            cells = [c for c in line.strip().strip("|").split("|")]
            line = "|".join(cells[:-1])
        nums.extend(float(m) for m in NUMBER.findall(line))
    return np.array(nums, dtype=np.float64)


def sample_indices(n: int) -> list[int]:
    """The flat indices of an array's samples: first, last and 6 evenly spaced (fewer if n < 8); an
    array whose samples are all equal stores one (index 0)."""
    if n == 0:
        return []
    return sorted(set(int(round(i)) for i in np.linspace(0, n - 1, 8)))


def _f(x) -> float:
    return float(x)


def fingerprint_array(a) -> dict:
    a = np.ascontiguousarray(np.asarray(a))
    if a.dtype.kind == "O":     # variable-length strings: hash their UTF-8 JSON
        blob = json.dumps([str(x) for x in a.ravel()]).encode()
        return {"dtype": "object", "shape": list(a.shape), "sha256": hashlib.sha256(blob).hexdigest()}
    fp = {"dtype": a.dtype.str, "shape": list(a.shape), "sha256": hashlib.sha256(a.tobytes()).hexdigest()}
    if a.dtype.kind in "biuf" and a.size:
        flat = a.ravel()
        with np.errstate(invalid="ignore"):
            fp["last"] = _f(flat[-1])
            fin = np.abs(flat[np.isfinite(flat)]) if a.dtype.kind == "f" else np.abs(flat.astype(np.float64))
            fp["maxabs"] = _f(fin.max()) if fin.size else float("nan")
        samples = [_f(flat[i]) for i in sample_indices(flat.size)]
        fp["samples"] = samples[:1] if all(s == samples[0] or (s != s and samples[0] != samples[0])
                                           for s in samples) else samples
    return fp


def _numeric_attrs(obj, prefix: str, out: dict) -> None:
    for k in obj.ncattrs():
        if k.startswith("_") or ATTR_EXCLUDE.search(k):
            continue
        v = obj.getncattr(k)
        if isinstance(v, (bool, np.bool_)):
            out[prefix + k] = int(v)
        elif isinstance(v, (int, float, np.integer, np.floating)):
            out[prefix + k] = int(v) if isinstance(v, (int, np.integer)) else float(v)


def fingerprint_nc(path: Path) -> dict:
    import netCDF4
    res_vars, attrs = {}, {}
    with netCDF4.Dataset(path) as ds:
        ds.set_auto_maskandscale(False)
        ds.set_always_mask(False)

        def walk(g, prefix):
            _numeric_attrs(g, prefix + "@", attrs)
            for name, v in g.variables.items():
                res_vars[prefix + name] = fingerprint_array(v[...])
                _numeric_attrs(v, prefix + name + "@", attrs)
            for gname, sub in g.groups.items():
                walk(sub, prefix + gname + "/")
        walk(ds, "/")
    return {"vars": res_vars, "attrs": attrs}


def fingerprint_npz(path: Path) -> dict:
    with np.load(path) as z:
        return {"vars": {k: fingerprint_array(z[k]) for k in sorted(z.files)}, "attrs": {}}


def _same(a, b) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def intersect(fp1: dict, fp2: dict) -> tuple[dict, list[str]]:
    """The fingerprints equal in both runs, and the names of those that differ."""
    keep, bad = {}, []
    for f in sorted(set(fp1) | set(fp2)):
        if f not in fp1 or f not in fp2:
            bad.append(f"{f}: written by one run only")
            continue
        kv, ka = {}, {}
        for k in fp1[f]["vars"]:
            if _same(fp1[f]["vars"][k], fp2[f]["vars"].get(k)):
                kv[k] = fp1[f]["vars"][k]
            else:
                bad.append(f"{f}:{k}")
        for k in fp1[f]["attrs"]:
            if _same(fp1[f]["attrs"][k], fp2[f]["attrs"].get(k)):
                ka[k] = fp1[f]["attrs"][k]
            else:
                bad.append(f"{f}:{k} (attribute)")
        keep[f] = {"vars": kv, "attrs": ka}
    return keep, bad


REF = 16   # hex digits of a sha256 naming its array in golden["arrays"] (the entry keeps the whole hash)


def array_ref(fp: dict) -> str:
    """An array's name in golden["arrays"]: its dtype, shape and bytes' sha256 hashed (empty arrays of
    different dtypes share the bytes' hash)."""
    return hashlib.sha256(json.dumps([fp["dtype"], fp["shape"], fp["sha256"]]).encode()).hexdigest()[:REF]


def pack(golden: dict) -> None:
    """Deduplicate in place: each case's files map a variable to REF hex digits (array_ref);
    the array fingerprints (with the whole sha256) are stored once under golden["arrays"][those digits]
    (identical arrays recur across backends and cases)."""
    arrays = golden.setdefault("arrays", {})
    for case in golden["cases"].values():
        for f in case["files"].values():
            for k, fp in list(f["vars"].items()):
                if isinstance(fp, dict):
                    ref = array_ref(fp)
                    if ref in arrays and not _same(arrays[ref], fp):
                        raise RuntimeError(f"array reference collision {ref}: raise REF")
                    arrays[ref] = fp
                    f["vars"][k] = ref
    used = {ref for c in golden["cases"].values() for f in c["files"].values() for ref in f["vars"].values()}
    for ref in set(arrays) - used:
        del arrays[ref]


def unpack(golden: dict) -> dict:
    """{case: {file: {"vars": {name: fingerprint}, "attrs": {...}}}} from a packed golden."""
    arrays = golden["arrays"]
    return {name: {f: {"vars": {k: arrays[ref] for k, ref in v["vars"].items()}, "attrs": v["attrs"]}
                   for f, v in c["files"].items()}
            for name, c in golden["cases"].items()}


# ---------------------------------------------------------------------------------------------------
# fmpy subprocess

def fmpy_sim(argv) -> None:
    ap = argparse.ArgumentParser(prog="record.py fmpy-sim")
    ap.add_argument("fmu")
    ap.add_argument("--fmi-type", required=True)
    ap.add_argument("--stop-time", type=float, required=True)
    ap.add_argument("--output-interval", type=float, required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    from fmpy import read_model_description, simulate_fmu
    md = read_model_description(a.fmu)
    names = [v.name for v in md.modelVariables
             if v.causality in ("output", "local") and v.type in ("Real", "Float64", "Integer", "Int32", "Int64", "Boolean")]
    # ME: fmpy's CVode at a fixed tolerance and output grid; CS: one communication step per output point
    kw = {"relative_tolerance": 1e-8} if a.fmi_type == "ModelExchange" else {}
    r = simulate_fmu(a.fmu, fmi_type=a.fmi_type, start_time=0.0, stop_time=a.stop_time,
                     output_interval=a.output_interval, output=names, **kw)
    np.savez(a.out, **{n: np.ascontiguousarray(r[n]) for n in r.dtype.names})


# ---------------------------------------------------------------------------------------------------

def main(argv=None) -> None:
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["fmpy-sim"]:
        return fmpy_sim(argv[1:])
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", action="append", help="record only these cases (merged into the existing JSON)")
    args = ap.parse_args(argv)
    old = json.loads(GOLDEN.read_text()) if (args.only and GOLDEN.exists()) else {}
    if old:
        old["cases"] = {n: {**c, "files": f} for (n, c), f in zip(old["cases"].items(), unpack(old).values())}
        old["arrays"] = {}
    golden = {"machine": machine_signature(), "cases": old.get("cases", {}), "timings": old.get("timings", {}),
              "nondeterministic": old.get("nondeterministic", {}), "skipped": SKIPPED,
              "arrays": old.get("arrays", {})}
    for case in cases():
        if args.only and case["name"] not in args.only:
            continue
        fps, walls = [], []
        for run in range(2):
            with tempfile.TemporaryDirectory(prefix=f"golden-{case['name']}-") as d:
                fp, wall, _ = run_case(case, Path(d))
            fps.append(fp)
            walls.append(round(wall, 2))
        keep, bad = intersect(*fps)
        nvars = sum(len(v["vars"]) for v in keep.values())
        print(f"{case['name']:40s} {walls[0]:6.1f} s {walls[1]:6.1f} s  {len(keep)} files, {nvars} vars"
              + (f"  NONDETERMINISTIC: {bad}" if bad else ""), flush=True)
        golden["cases"][case["name"]] = {"steps": case["steps"], "outputs": case["outputs"],
                                         "stdout": case.get("stdout", False),
                                         "stdout_drop_last_column": case.get("stdout_drop_last_column", False),
                                         "files": keep}
        golden["timings"][case["name"]] = walls
        if bad:
            golden["nondeterministic"][case["name"]] = bad
        else:
            golden["nondeterministic"].pop(case["name"], None)
        pack(golden)     # written after every case: an interrupted recording keeps what it has
        GOLDEN.write_text(json.dumps(golden, indent=None, separators=(",", ":"), sort_keys=True) + "\n")
    print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()

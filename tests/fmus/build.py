"""Build the test FMUs from the C sources here (gcc, fmpy's FMI headers) into .fmu archives.

Each model is one C file (its equations) on the shared FMI layer frame.h; this module writes its
modelDescription.xml (FMI 2.0 or 3.0) from the table below, generates Error stubs for the FMI
functions the frame does not implement (fmpy resolves every function of the API), compiles and
zips. ``build(model, version, folder)`` returns the archive's path.
"""

from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

HERE = Path(__file__).parent

KPA = ("kPa", {"kg": 1, "m": -1, "s": -2}, 1000.0)

# variable: (name, vr, type, causality, variability, initial, start, unit, derivative-of vr)
MODELS = {
    "bouncing": dict(
        token="{cosim-test-bouncing}", states=[(1, 2), (3, 4)], indicators=[1], outputs=[1],
        variables=[("time", 0, "Real", "independent", "continuous", None, None, "", None),
                   ("h", 1, "Real", "output", "continuous", "exact", 1.0, "m", None),
                   ("der(h)", 2, "Real", "local", "continuous", None, None, "m/s", 1),
                   ("v", 3, "Real", "local", "continuous", "exact", 0.0, "m/s", None),
                   ("der(v)", 4, "Real", "local", "continuous", None, None, "m/s2", 3),
                   ("g", 5, "Real", "parameter", "fixed", "exact", 9.81, "m/s2", None),
                   ("e", 6, "Real", "parameter", "tunable", "exact", 0.7, "", None)],
        units={"m": ({"m": 1}, 1.0), "m/s": ({"m": 1, "s": -1}, 1.0), "m/s2": ({"m": 1, "s": -2}, 1.0)}),
    "stair": dict(
        token="{cosim-test-stair}", states=[(1, 2)], indicators=[], outputs=[3],
        variables=[("time", 0, "Real", "independent", "continuous", None, None, "", None),
                   ("x", 1, "Real", "local", "continuous", "exact", 0.0, "", None),
                   ("der(x)", 2, "Real", "local", "continuous", None, None, "", 1),
                   ("y", 3, "Real", "output", "discrete", None, None, "", None),
                   ("fail_after", 4, "Real", "parameter", "fixed", "exact", 0.0, "s", None),
                   ("extra_rounds", 5, "Integer", "parameter", "fixed", "exact", 0, "", None),
                   ("pending", 6, "Integer", "local", "discrete", "exact", 0, "", None)],
        units={"s": ({"s": 1}, 1.0)}),
    "linear": dict(
        token="{cosim-test-linear}", states=[(1, 2), (3, 4)], indicators=[], outputs=[6], dd=True,
        variables=[("time", 0, "Real", "independent", "continuous", None, None, "", None),
                   ("x1", 1, "Real", "local", "continuous", "exact", 0.0, "", None),
                   ("der(x1)", 2, "Real", "local", "continuous", None, None, "", 1),
                   ("x2", 3, "Real", "local", "continuous", "exact", 0.0, "", None),
                   ("der(x2)", 4, "Real", "local", "continuous", None, None, "", 3),
                   ("u", 5, "Real", "input", "continuous", None, 1.0, "", None),
                   ("y", 6, "Real", "output", "continuous", None, None, "kPa", None),
                   ("k", 7, "Real", "parameter", "fixed", "exact", 4.0, "", None),
                   ("c", 8, "Real", "parameter", "fixed", "exact", 0.4, "", None)],
        deps={2: [3], 4: [1, 3, 5], 6: [1]}, units={"kPa": ({"kg": 1, "m": -1, "s": -2}, 1000.0)}),
    "vanderpol": dict(
        token="{cosim-test-vanderpol}", states=[(1, 2), (3, 4)], indicators=[1], outputs=[6], dd=True,
        variables=[("time", 0, "Real", "independent", "continuous", None, None, "", None),
                   ("x1", 1, "Real", "local", "continuous", "exact", 2.0, "", None),
                   ("der(x1)", 2, "Real", "local", "continuous", None, None, "", 1),
                   ("x2", 3, "Real", "local", "continuous", "exact", 0.0, "", None),
                   ("der(x2)", 4, "Real", "local", "continuous", None, None, "", 3),
                   ("u", 5, "Real", "input", "continuous", None, 0.0, "", None),
                   ("y", 6, "Real", "output", "continuous", None, None, "", None),
                   ("mu", 7, "Real", "parameter", "fixed", "exact", 1.0, "", None)],
        deps={2: [3], 4: [1, 3, 5], 6: [1]}, units={}),
    "decay": dict(
        token="{cosim-test-decay}", states=[(1, 2)], indicators=[], outputs=[1, 3], dd=True,
        variables=[("time", 0, "Real", "independent", "continuous", None, None, "", None),
                   ("x", 1, "Real", "output", "continuous", "exact", 1.0, "", None),
                   ("der(x)", 2, "Real", "local", "continuous", None, None, "", 1),
                   ("a", 3, "Real", "output", "continuous", "approx", 2.0, "", None),
                   ("r", 4, "Real", "local", "continuous", None, None, "", None),
                   ("k", 5, "Real", "parameter", "fixed", "exact", 2.0, "", None),
                   ("dae", 6, "Boolean", "structuralParameter", "tunable", None, False, "", None)],
        dae=dict(enable=6, algebraic=[3], residual=[4]), units={}),
    "nanout": dict(
        token="{cosim-test-nanout}", states=[(1, 2)], indicators=[], outputs=[3],
        variables=[("time", 0, "Real", "independent", "continuous", None, None, "", None),
                   ("x", 1, "Real", "local", "continuous", "exact", 1.0, "", None),
                   ("der(x)", 2, "Real", "local", "continuous", None, None, "", 1),
                   ("y", 3, "Real", "output", "continuous", None, None, "", None),
                   ("c", 4, "Real", "parameter", "fixed", "exact", 2.0, "", None)],
        units={}),
    # no continuous states: time events and discrete updates only (FMI 3 adds a UInt64 output)
    "counter": dict(
        token="{cosim-test-counter}", states=[], indicators=[], outputs=[2, 3, 5, 20],
        variables=[("time", 0, "Real", "independent", "continuous", None, None, "", None),
                   ("period", 1, "Real", "parameter", "fixed", "exact", 1.0, "s", None),
                   ("level", 2, "Real", "output", "discrete", None, None, "", None),
                   ("count", 3, "Integer", "output", "discrete", None, None, "", None),
                   ("stop_at", 4, "Integer", "parameter", "fixed", "exact", 0, "", None),
                   ("odd", 5, "Boolean", "output", "discrete", None, None, "", None),
                   ("total", 20, "UInt64", "output", "discrete", None, None, "", None),
                   ("label", 21, "String", "output", "discrete", None, None, "", None)],
        units={"s": ({"s": 1}, 1.0)}),
    # the counter's binary with nothing the DAE can carry: no states, a String output only
    "silent": dict(
        source="counter", token="{cosim-test-counter}", states=[], indicators=[], outputs=[21],
        variables=[("time", 0, "Real", "independent", "continuous", None, None, "", None),
                   ("period", 1, "Real", "parameter", "fixed", "exact", 1.0, "s", None),
                   ("label", 21, "String", "output", "discrete", None, None, "", None)],
        units={"s": ({"s": 1}, 1.0)}),
    # FMI 3 only: a Float32 input, a discrete Int32 input, a Float32 output
    "typed": dict(
        token="{cosim-test-typed}", states=[(1, 2)], indicators=[], outputs=[101],
        variables=[("time", 0, "Real", "independent", "continuous", None, None, "", None),
                   ("x", 1, "Real", "local", "continuous", "exact", 0.0, "", None),
                   ("der(x)", 2, "Real", "local", "continuous", None, None, "", 1),
                   ("k", 4, "Integer", "input", "discrete", None, 1, "", None),
                   ("u", 100, "Float32", "input", "continuous", None, 1.0, "", None),
                   ("y", 101, "Float32", "output", "continuous", None, None, "", None)],
        deps={2: [4, 100], 101: [1]}, units={}),
    "dahlquist": dict(
        token="{cosim-test-dahlquist}", states=[(1, 2)], indicators=[], outputs=[1],
        variables=[("time", 0, "Real", "independent", "continuous", None, None, "", None),
                   ("x", 1, "Real", "output", "continuous", "exact", 1.0, "", None),
                   ("der(x)", 2, "Real", "local", "continuous", None, None, "", 1),
                   ("lambda", 3, "Real", "parameter", "fixed", "exact", 1.0, "1/s", None),
                   ("stop_at", 4, "Integer", "parameter", "fixed", "exact", 0, "", None)],
        deps={2: [1], 1: []}, units={"1/s": ({"s": -1}, 1.0)}),
}
# Van der Pol with a fault compiled in (hostile.c; build(..., defines={"HOSTILE": kind, "AFTER": n}))
MODELS["hostile"] = dict(MODELS["vanderpol"], source="hostile")

#: FMI 3 types FMI 2 lacks: such variables are left out of an FMI 2 description
FMI3_ONLY = ("Float32", "Int8", "UInt8", "Int16", "UInt16", "UInt32", "Int64", "UInt64")


def _fmt(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    return repr(float(x)) if isinstance(x, float) else str(x)


def _units_xml(units: dict) -> str:
    if not units:
        return ""
    rows = []
    for name, (exps, factor) in units.items():
        attrs = " ".join(f'{k}="{v}"' for k, v in exps.items())
        fac = f' factor="{factor!r}"' if factor != 1.0 else ""
        rows.append(f'    <Unit name={quoteattr(name)}><BaseUnit {attrs}{fac}/></Unit>')
    return "  <UnitDefinitions>\n" + "\n".join(rows) + "\n  </UnitDefinitions>\n"


def model_description(model: str, version: int, identifier: str, dd: bool | None = None,
                      interfaces=("ModelExchange", "CoSimulation")) -> str:
    spec = MODELS[model]
    dd = spec.get("dd", False) if dd is None else dd
    deps = spec.get("deps", {})
    head = '<?xml version="1.0" encoding="UTF-8"?>\n'
    itf = []
    if version == 3:
        if "ModelExchange" in interfaces:
            itf.append(f'  <ModelExchange modelIdentifier="{identifier}" providesDirectionalDerivatives="{_fmt(dd)}" '
                       f'needsCompletedIntegratorStep="false"/>')
        if "CoSimulation" in interfaces:
            itf.append(f'  <CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true" '
                       f'providesDirectionalDerivatives="{_fmt(dd)}"/>')
        rows = []
        for name, vr, typ, caus, var, init, start, unit, der in spec["variables"]:
            tag = {"Real": "Float64", "Integer": "Int32"}.get(typ, typ)
            a = [f"name={quoteattr(name)}", f'valueReference="{vr}"', f'causality="{caus}"', f'variability="{var}"']
            if init:
                a.append(f'initial="{init}"')
            if start is not None:
                a.append(f'start="{_fmt(start)}"')
            if unit:
                a.append(f"unit={quoteattr(unit)}")
            if der is not None:
                a.append(f'derivative="{der}"')
            rows.append(f"    <{tag} {' '.join(a)}/>")
        struct = []

        def dep(vr):
            return f' dependencies="{" ".join(map(str, deps[vr]))}"' if vr in deps else ""
        for vr in spec["outputs"]:
            struct.append(f'    <Output valueReference="{vr}"{dep(vr)}/>')
        for _, d in spec["states"]:
            struct.append(f'    <ContinuousStateDerivative valueReference="{d}"{dep(d)}/>')
        for vr in sorted(set(spec["outputs"]) | {d for _, d in spec["states"]}):
            init = next(v[5] for v in spec["variables"] if v[1] == vr)
            if init != "exact":
                struct.append(f'    <InitialUnknown valueReference="{vr}"/>')
        for vr in spec["indicators"]:
            struct.append(f'    <EventIndicator valueReference="{vr}"/>')
        return (head + f'<fmiModelDescription fmiVersion="3.0" modelName="{model}" '
                f'instantiationToken="{spec["token"]}">\n' + "\n".join(itf) + "\n" + _units_xml(spec["units"])
                + "  <ModelVariables>\n" + "\n".join(rows) + "\n  </ModelVariables>\n  <ModelStructure>\n"
                + "\n".join(struct) + "\n  </ModelStructure>\n</fmiModelDescription>\n")
    return _description2(model, spec, identifier, dd, deps, interfaces, head)


def _description2(model, spec, identifier, dd, deps, interfaces, head) -> str:
    """The FMI 2.0 modelDescription.xml of a model (the FMI 3 types FMI 2 lacks left out)."""
    itf = []
    # FMI 2.0: Real/Integer/Boolean children, indices (1-based) instead of value references
    if "ModelExchange" in interfaces:
        itf.append(f'  <ModelExchange modelIdentifier="{identifier}" providesDirectionalDerivative="{_fmt(dd)}"/>')
    if "CoSimulation" in interfaces:
        itf.append(f'  <CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true" '
                   f'providesDirectionalDerivative="{_fmt(dd)}"/>')
    variables = [v for v in spec["variables"] if v[2] not in FMI3_ONLY]
    index = {v[1]: k + 1 for k, v in enumerate(variables)}
    rows = _rows2(variables, index)

    def dep2(vr):
        return f' dependencies="{" ".join(str(index[k]) for k in deps[vr] if k in index)}"' if vr in deps else ""
    outs = "".join(f'      <Unknown index="{index[vr]}"{dep2(vr)}/>\n' for vr in spec["outputs"] if vr in index)
    ders = "".join(f'      <Unknown index="{index[d]}"{dep2(d)}/>\n' for _, d in spec["states"])
    init_vrs = sorted((index[vr] for vr in set(spec["outputs"]) | {d for _, d in spec["states"]}
                       if vr in index and next(v[5] for v in variables if v[1] == vr) != "exact"))
    inits = "".join(f'      <Unknown index="{i}"/>\n' for i in init_vrs)
    struct = (("    <Outputs>\n" + outs + "    </Outputs>\n") if outs else "") + \
        (("    <Derivatives>\n" + ders + "    </Derivatives>\n") if ders else "") + \
        (("    <InitialUnknowns>\n" + inits + "    </InitialUnknowns>\n") if inits else "")
    return (head + f'<fmiModelDescription fmiVersion="2.0" modelName="{model}" guid="{spec["token"]}" '
            f'numberOfEventIndicators="{len(spec["indicators"])}">\n' + "\n".join(itf) + "\n"
            + _units_xml(spec["units"]) + "  <ModelVariables>\n" + "\n".join(rows)
            + "\n  </ModelVariables>\n  <ModelStructure>\n" + struct + "  </ModelStructure>\n</fmiModelDescription>\n")


def _rows2(variables, index) -> list[str]:
    """FMI 2 <ScalarVariable> elements of the variable table."""
    rows = []
    for name, vr, typ, caus, var, init, start, unit, der in variables:
        a = [f"name={quoteattr(name)}", f'valueReference="{vr}"', f'causality="{caus}"', f'variability="{var}"']
        if caus == "structuralParameter":
            a[2] = 'causality="parameter"'
            a[3] = 'variability="fixed"'
        if init and caus not in ("parameter", "structuralParameter"):
            a.append(f'initial="{init}"')
        t = []
        if start is not None:
            t.append(f'start="{_fmt(start)}"')
        if unit:
            t.append(f"unit={quoteattr(unit)}")
        if der is not None:
            t.append(f'derivative="{index[der]}"')
        rows.append(f"    <ScalarVariable {' '.join(a)}><{typ} {' '.join(t)}/></ScalarVariable>")
    return rows


def dae_manifest(model: str) -> str | None:
    d = MODELS[model].get("dae")
    if not d:
        return None
    algs = "".join(f'    <AlgebraicVariable valueReference="{vr}"/>\n' for vr in d["algebraic"])
    res = "".join(f'      <Formulation index="{k + 1}" valueReference="{vr}"/>\n' for k, vr in enumerate(d["residual"]))
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiLayeredStandardManifest '
            'xmlns="http://fmi-standard.org/fmi-ls-manifest" xmlns:fmi-ls="http://fmi-standard.org/fmi-ls-manifest" '
            'fmi-ls:fmi-ls-name="fmi-ls-dae" fmi-ls:fmi-ls-version="" fmi-ls:fmi-ls-description="DAE">\n'
            f'  <EnableDAE valueReference="{d["enable"]}"/>\n  <AlgebraicVariables>\n{algs}  </AlgebraicVariables>\n'
            f'  <ModelStructure>\n    <Residual>\n{res}    </Residual>\n  </ModelStructure>\n'
            '</fmiLayeredStandardManifest>\n')


def include_dir() -> Path:
    import fmpy
    return Path(fmpy.__file__).parent / "c-code"


def stubs(version: int, source: str) -> str:
    """Error stubs for every FMI function the model's translation unit does not define."""
    header = (include_dir() / f"fmi{version}FunctionTypes.h").read_text()
    body = "\n".join(l for l in header.splitlines() if not l.lstrip().startswith(("/*", "*", "//")))
    out = [f'#include "fmi{version}Functions.h"']
    for ret, name, args in re.findall(r"typedef\s+([\w\s\*]+?)\s*(fmi%d\w+)TYPE\s*\(([^;]*?)\)\s*;" % version, body, re.S):
        if re.search(r"\b%s\s*\(" % name, source):
            continue
        ret = " ".join(ret.split())
        value = {"void": "", "fmi%dStatus" % version: " fmi%dError" % version}.get(ret, " 0")
        out.append(f"{ret} {name}({' '.join(args.split())}) {{ return{value}; }}".replace("return ;", "return;"))
    return "\n".join(out) + "\n"


def build(model: str, version: int, folder: str | Path, identifier: str | None = None, dd: bool | None = None,
          interfaces=("ModelExchange", "CoSimulation"), defines: dict | None = None) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    identifier = identifier or f"{model}{version}"
    src = HERE / f"{MODELS[model].get('source', model)}.c"
    source = src.read_text() + (HERE / "frame.h").read_text()
    stub = folder / f"{identifier}_stubs.c"
    stub.write_text(stubs(version, source))
    so = folder / f"{identifier}.so"
    cmd = ["gcc", "-O2", "-fPIC", "-shared", "-std=gnu2x", f"-DFMI_VERSION={version}", f"-I{HERE}",
           f"-I{include_dir()}", "-fvisibility=hidden", *[f"-D{k}={v}" for k, v in (defines or {}).items()],
           "-o", str(so), str(src), str(stub), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    platform = "x86_64-linux" if version == 3 else "linux64"
    fmu = folder / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", model_description(model, version, identifier, dd, interfaces))
        z.write(so, f"binaries/{platform}/{identifier}.so")
        manifest = dae_manifest(model)
        if manifest and version == 3:
            z.writestr("extra/org.fmi-standard.fmi-ls-dae/fmi-ls-manifest.xml", manifest)
    return fmu

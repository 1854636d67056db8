"""modelDescription.xml for FMI 3.0 and FMI 2.0 (and FMI 3.0's buildDescription.xml), from the
variable table of :mod:`cosim.fmi.exporter.variables`: units (with their SI base-unit exponents),
descriptions, nominals, the model structure and the capabilities of the runtime."""

from __future__ import annotations

import datetime
from xml.sax.saxutils import quoteattr

from cosim.core.version import __version__
from cosim.core import units
from cosim.fmi.exporter import variables as V

_BASE = {"kilogram": "kg", "meter": "m", "second": "s", "ampere": "A", "kelvin": "K", "mole": "mol",
         "candela": "cd", "radian": "rad"}
LOG_CATEGORIES = (("logEvents", "events: indicator crossings and the mode switches and resets they cause"),
                  ("logStatusError", "errors: bad calls, bad values, solver failures"))


def _attrs(**kw) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None)


def _num(x: float) -> str:
    x = float(x)
    if x != x:
        return "NaN"
    if x in (float("inf"), float("-inf")):
        return "INF" if x > 0 else "-INF"   # xs:double spelling
    return repr(x)


def _nominal(v) -> str | None:
    """The ``nominal`` attribute of a Float64 variable: the scale the compiler's layout gives the
    unknown (states, their derivatives -- z' is scaled as z, per second --, algebraics), the declared
    typical magnitude of an output or input, a parameter's own magnitude. FMI 2.0 and 3.0 require
    nominal > 0: a zero, infinite or missing scale is left out (the importer's default, 1), as it is
    for time, the event indicators (their scale is the crossing function's, which the model does not
    declare), the calculated parameters and cosim.last_event_time."""
    if v.type != V.FLOAT or v.nominal is None:
        return None
    x = float(v.nominal)
    return _num(x) if 0.0 < x < float("inf") else None


def base_units(unit: str) -> dict[str, str]:
    """SI base-unit exponents (and factor) of ``unit`` for a <BaseUnit> element."""
    ureg = units.registry()
    q = ureg.Quantity(1.0, unit).to_base_units()
    out = {}
    for name, exp in q.units._units.items():
        if name not in _BASE:
            raise ValueError(f"unit {unit!r}: base unit {name} has no FMI name")
        out[_BASE[name]] = str(int(exp)) if float(exp).is_integer() else None
        if out[_BASE[name]] is None:
            raise ValueError(f"unit {unit!r}: non-integer exponent {exp} of {name}")
    if abs(q.magnitude - 1.0) > 1e-15:
        out["factor"] = _num(q.magnitude)
    return out


def _unit_definitions(variables) -> str:
    used = sorted({v.unit for v in variables if v.unit and v.type == V.FLOAT})
    lines = ["  <UnitDefinitions>"]
    for u in used:
        lines.append(f"    <Unit{_attrs(name=u)}><BaseUnit{_attrs(**base_units(u))}/></Unit>")
    lines.append("  </UnitDefinitions>")
    return "\n".join(lines) if used else ""


def _log_categories() -> str:
    return ("  <LogCategories>\n" + "\n".join(f"    <Category{_attrs(name=n, description=d)}/>"
                                            for n, d in LOG_CATEGORIES) + "\n  </LogCategories>")


def _experiment(scene) -> str:
    e, s = scene.experiment, scene.solver
    return (f"  <DefaultExperiment{_attrs(startTime=_num(e.start), stopTime=_num(e.end), tolerance=_num(s.rtol), stepSize=_num(e.output_interval))}/>")


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def _describe(scene, sub) -> str:
    what = ", ".join(sub.selected)
    inputs = ", ".join(p.target for p in sub.ports) or "none"
    return (f"cosim scene '{scene.name}': components {what}; inputs {inputs}. Model Exchange: derivatives by Newton "
            f"on the generated Jacobian; Co-Simulation: SUNDIALS IDA (rtol {scene.solver.rtol:g}), events inside each "
            f"step")


def _deps3(deps, vr):
    if deps is None or vr not in deps:
        return {}
    return {"dependencies": " ".join(map(str, deps[vr])), "dependenciesKind": " ".join("dependent" for _ in deps[vr])}


def model_description_3(scene, sub, variables, ident: str, token: str, deps=None) -> str:
    caps = dict(canGetAndSetFMUState="true", canSerializeFMUState="true")
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f"<fmiModelDescription{_attrs(fmiVersion='3.0', modelName=ident, description=_describe(scene, sub), instantiationToken=token, generationTool=f'cosim {__version__}', generationDateAndTime=_now(), variableNamingConvention='flat')}>",
             f"  <ModelExchange{_attrs(modelIdentifier=ident, needsCompletedIntegratorStep='false', providesDirectionalDerivatives='true', **caps)}/>",
             f"  <CoSimulation{_attrs(modelIdentifier=ident, canHandleVariableCommunicationStepSize='true', hasEventMode='false', providesDirectionalDerivatives='false', **caps)}/>",
             _unit_definitions(variables), _log_categories(), _experiment(scene), "  <ModelVariables>"]
    lines += [_variable_3(v) for v in variables]
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    for v in variables:
        if v.causality == "output":
            lines.append(f"    <Output{_attrs(valueReference=v.vr, **_deps3(deps, v.vr))}/>")
    for v in variables:
        if v.kind == V.DER:
            lines.append(f"    <ContinuousStateDerivative{_attrs(valueReference=v.vr, **_deps3(deps, v.vr))}/>")
    for v in variables:
        if (v.causality == "output" and v.initial != "exact") or v.kind == V.DER or v.causality == "calculatedParameter":
            lines.append(f"    <InitialUnknown{_attrs(valueReference=v.vr)}/>")
    for v in variables:
        if v.kind == V.INDICATOR:
            lines.append(f"    <EventIndicator{_attrs(valueReference=v.vr)}/>")
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(line for line in lines if line) + "\n"


#: the FMI 3 element of each value type (integers: Int64, wide enough for any event count)
_TAG_3 = {V.FLOAT: "Float64", V.BOOLEAN: "Boolean", V.INTEGER: "Int64"}


def _variable_3(v) -> str:
    """One FMI 3 variable element; only Float64 carries a unit, a nominal and a derivative."""
    common = dict(name=v.name, valueReference=v.vr, description=v.description or None, causality=v.causality,
                  variability=v.variability, initial=v.initial)
    if v.type != V.FLOAT:
        return f"    <{_TAG_3[v.type]}{_attrs(**common)}/>"
    extra = {"derivative": v.state_vr} if v.kind == V.DER else {}
    return f"    <Float64{_attrs(**common, unit=v.unit or None, nominal=_nominal(v), start=_num(v.start) if v.start is not None else None, **extra)}/>"


def model_description_2(scene, sub, variables, ident: str, token: str, sources: list[str], deps=None) -> str:
    listed = [v for v in variables if v.kind != V.TIME]   # FMI 2: no independent variable needed
    index = {v.vr: k + 1 for k, v in enumerate(listed)}
    n_ev = sum(1 for v in variables if v.kind == V.INDICATOR)
    files = "".join(f"<File{_attrs(name=f)}/>" for f in sources)
    caps = dict(canGetAndSetFMUstate="true", canSerializeFMUstate="true")
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f"<fmiModelDescription{_attrs(fmiVersion='2.0', modelName=ident, guid=token, description=_describe(scene, sub), generationTool=f'cosim {__version__}', generationDateAndTime=_now(), variableNamingConvention='flat', numberOfEventIndicators=n_ev)}>",
             f"  <ModelExchange{_attrs(modelIdentifier=ident, completedIntegratorStepNotNeeded='true', providesDirectionalDerivative='true', **caps)}><SourceFiles>{files}</SourceFiles></ModelExchange>",
             f"  <CoSimulation{_attrs(modelIdentifier=ident, canHandleVariableCommunicationStepSize='true', providesDirectionalDerivative='false', **caps)}><SourceFiles>{files}</SourceFiles></CoSimulation>",
             _unit_definitions(listed), _log_categories(), _experiment(scene), "  <ModelVariables>"]
    lines += [_scalar_variable_2(v, index) for v in listed]
    lines.append("  </ModelVariables>")
    lines += _model_structure_2(listed, index, deps)
    lines.append("</fmiModelDescription>")
    return "\n".join(line for line in lines if line) + "\n"


def _scalar_variable_2(v, index: dict[int, int]) -> str:
    """One <ScalarVariable> (Real, Boolean or Integer); ``index``: vr -> its 1-based position in the list."""
    initial = v.initial if v.causality not in ("input",) else None
    if v.causality == "parameter":
        initial = None   # exact is the default (and the only choice) for a fixed parameter
    head = f"    <ScalarVariable{_attrs(name=v.name, valueReference=v.vr, description=v.description or None, causality=v.causality, variability=v.variability, initial=initial)}>"
    if v.type != V.FLOAT:   # FMI 2's Boolean and Integer have no unit or nominal
        return head + ("<Boolean/>" if v.type == V.BOOLEAN else "<Integer/>") + "</ScalarVariable>"
    real = dict(unit=v.unit or None,
                nominal=_nominal(v),
                start=_num(v.start) if v.start is not None else None,
                derivative=index[v.state_vr] if v.kind == V.DER else None)
    return head + f"<Real{_attrs(**real)}/></ScalarVariable>"


def _model_structure_2(listed, index: dict[int, int], deps) -> list[str]:
    """The <ModelStructure> lines: outputs and derivatives with their dependencies, initial unknowns."""
    outputs = [v for v in listed if v.causality == "output"]
    ders = [v for v in listed if v.kind == V.DER]
    initial = sorted({index[v.vr] for v in listed if (v.causality == "output" and v.initial != "exact")
                      or v.kind == V.DER or v.causality == "calculatedParameter"})
    vr_of = {k + 1: v.vr for k, v in enumerate(listed)}

    def unknown(i, with_deps):
        vr = vr_of[i]
        if not with_deps or deps is None or vr not in deps:
            return f"<Unknown{_attrs(index=i)}/>"
        d = [index[k] for k in deps[vr]]
        return f"<Unknown{_attrs(index=i, dependencies=' '.join(map(str, d)), dependenciesKind=' '.join('dependent' for _ in d))}/>"

    lines = ["  <ModelStructure>"]
    for tag, group, with_deps in (("Outputs", [index[v.vr] for v in outputs], True),
                                  ("Derivatives", [index[v.vr] for v in ders], True),
                                  ("InitialUnknowns", initial, False)):
        if group:
            lines.append(f"    <{tag}>" + "".join(unknown(i, with_deps) for i in group) + f"</{tag}>")
    lines.append("  </ModelStructure>")
    return lines


def build_description_3(ident: str, sources: list[str], libraries: list[str]) -> str:
    files = "\n".join(f"        <SourceFile{_attrs(name=f)}/>" for f in sources)
    libs = "\n".join(f"      <Library{_attrs(name=lib, description='SUNDIALS 7 (bundled in binaries/)')}/>"
                     for lib in libraries)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<fmiBuildDescription fmiVersion="3.0">\n'
            f"  <BuildConfiguration{_attrs(modelIdentifier=ident, description='C99; needs SUNDIALS 7 (IDA, dense and band linear solvers); see sources/README.txt')}>\n"
            f"    <SourceFileSet{_attrs(language='C99', compiler='gcc', compilerOptions='-ffp-contract=off')}>\n"
            f"{files}\n    </SourceFileSet>\n{libs}\n"
            "  </BuildConfiguration>\n</fmiBuildDescription>\n")

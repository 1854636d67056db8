"""FMU archives: checked before any native code is loaded.

:func:`inspect` opens an ``.fmu`` (a zip file) without extracting it, refuses what cannot be run
safely or at all -- a corrupt archive, an entry whose path escapes the archive's folder (absolute,
``..``, a drive letter, a symbolic link), an oversized archive (zip bomb), an unsupported FMI
version (1.0), a model description that is not well-formed or declares a DTD, a missing
interface, no binary for this platform -- each with a message naming the file and what was
expected, and returns what the importer needs from ``modelDescription.xml`` (read here, not by
fmpy: fmpy drops FMI 3's ``providesDirectionalDerivatives``) and from the fmi-ls-dae manifest.
:func:`extract` then unpacks the checked archive into a folder of regular files only.

Nothing in this module loads or runs code from the FMU.
"""

from __future__ import annotations

import math
import os
import platform
import stat
import sys
import xml.etree.ElementTree as ET
import xml.parsers.expat
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from cosim.core.errors import CosimError

MAX_ARCHIVE_BYTES = 2 ** 31          # unpacked size of all entries
MAX_ENTRIES = 100_000
MAX_XML_BYTES = 64 * 2 ** 20
DAE_MANIFEST = "extra/org.fmi-standard.fmi-ls-dae/fmi-ls-manifest.xml"


class FmuError(CosimError):
    """An FMU that is refused (before any of its code is loaded) or failed; names the file."""


# -- what the importer reads ------------------------------------------------------------------------

@dataclass(frozen=True)
class Variable:
    name: str
    vr: int
    type: str                 # Real | Integer | Boolean | String | Enumeration (FMI 2); Float64 ... (FMI 3)
    causality: str            # parameter | calculatedParameter | input | output | local | independent | structuralParameter
    variability: str          # constant | fixed | tunable | discrete | continuous
    initial: str | None
    start: object             # parsed start value or None
    unit: str                 # "" when none is declared
    description: str = ""
    derivative: int | None = None   # vr of the state this variable is the derivative of
    nominal: float | None = None

    @property
    def is_real(self) -> bool:
        return self.type in ("Real", "Float64", "Float32")


_SI_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class BaseUnit:
    """A unit's definition in SI (FMI <BaseUnit>): value_SI = factor * value + offset."""
    exponents: tuple[tuple[str, int], ...]
    factor: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Interface:
    kind: str                 # ModelExchange | CoSimulation
    model_identifier: str
    provides_directional_derivatives: bool
    needs_completed_integrator_step: bool
    can_get_and_set_state: bool
    can_handle_variable_step: bool
    binary: str               # archive member of this platform's shared library


@dataclass(frozen=True)
class Dae:
    """The fmi-ls-dae layered standard: a structural Boolean enabling DAE mode, algebraic
    variables the importer sets, residuals it reads."""
    enable_vr: int
    algebraic_vrs: tuple[int, ...]
    residual_vrs: tuple[int, ...]


@dataclass
class FmuInfo:
    path: Path
    fmi_version: int          # 2 or 3
    model_name: str
    token: str                # FMI 2 guid / FMI 3 instantiationToken
    interfaces: dict[str, Interface]
    variables: list[Variable]
    units: dict[str, BaseUnit | None]
    states: list[tuple[int, int]]          # (state vr, derivative vr) in ModelStructure order
    outputs: list[int]
    n_event_indicators: int
    dependencies: dict[int, tuple[int, ...] | None]   # unknown vr -> declared known vrs (None: all)
    dae: Dae | None = None
    default_tolerance: float | None = None
    indicator_vrs: list[int] = field(default_factory=list)   # FMI 3: the EventIndicator variables
    #: the <DefaultExperiment>'s startTime, stopTime, stepSize (s; None where absent or not a finite number)
    default_experiment: tuple[float | None, float | None, float | None] = (None, None, None)
    by_vr: dict[int, Variable] = field(default_factory=dict)
    by_name: dict[str, Variable] = field(default_factory=dict)
    generation_tool: str = ""   # the description's generationTool (cosim's exports say "cosim X.Y")

    def __post_init__(self):
        self.by_vr = {v.vr: v for v in self.variables if v.is_real}
        self.by_name = {v.name: v for v in self.variables}

    def real(self, vr: int) -> Variable:
        for v in self.variables:
            if v.vr == vr and v.is_real:
                return v
        raise FmuError(f"{self.path}: no real variable with value reference {vr}")

    def interface(self, kind: str) -> Interface:
        if kind not in self.interfaces:
            have = ", ".join(self.interfaces) or "none"
            raise FmuError(f"{self.path}: the FMU has no {kind} interface (it has: {have})")
        return self.interfaces[kind]


# -- the platform -------------------------------------------------------------------------------------

def platform_folders() -> tuple[str, str]:
    """(FMI 2 folder, FMI 3 folder) of binaries this machine can load, e.g. ('linux64', 'x86_64-linux')."""
    machine = platform.machine().lower()
    arch3 = {"amd64": "x86_64", "x86_64": "x86_64", "aarch64": "aarch64", "arm64": "aarch64",
             "i686": "x86", "i386": "x86"}.get(machine, machine)
    if sys.platform.startswith("linux"):
        return ("linux64" if arch3 in ("x86_64", "aarch64") else "linux32"), f"{arch3}-linux"
    if sys.platform == "darwin":
        return "darwin64", f"{arch3}-darwin"
    if sys.platform in ("win32", "cygwin"):
        return ("win64" if arch3 == "x86_64" else "win32"), f"{arch3}-windows"
    return sys.platform, f"{arch3}-{sys.platform}"


def library_suffix() -> str:
    return {"darwin": ".dylib", "win32": ".dll", "cygwin": ".dll"}.get(sys.platform, ".so")


# -- the archive --------------------------------------------------------------------------------------

def _member_problem(info: zipfile.ZipInfo) -> str | None:
    name = info.filename
    if "\x00" in name:
        return "contains a NUL character"
    if name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":"):
        return "is an absolute path"
    parts = PurePosixPath(name.replace("\\", "/")).parts
    if any(p == ".." for p in parts):
        return "climbs out of the archive's folder ('..')"
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        return "is a symbolic link"
    if stat.S_IFMT(mode) and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        return "is not a regular file or folder"
    return None


def _open(path: Path) -> zipfile.ZipFile:
    if not path.exists():
        raise FmuError(f"{path}: no such file (expected an .fmu archive)")
    if not path.is_file():
        raise FmuError(f"{path}: not a regular file (expected an .fmu archive)")
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise FmuError(f"{path}: not a valid FMU: the archive is corrupt or not a zip file ({exc})") from None
    try:
        infos = zf.infolist()
        if len(infos) > MAX_ENTRIES:
            raise FmuError(f"{path}: refused: {len(infos)} entries (at most {MAX_ENTRIES})")
        total = 0
        for info in infos:
            why = _member_problem(info)
            if why:
                raise FmuError(f"{path}: refused: the entry {info.filename!r} {why}; "
                               f"an FMU's files must stay inside its folder")
            total += info.file_size
        if total > MAX_ARCHIVE_BYTES:
            raise FmuError(f"{path}: refused: unpacks to {total} bytes (at most {MAX_ARCHIVE_BYTES})")
        bad = zf.testzip()
        if bad is not None:
            raise FmuError(f"{path}: not a valid FMU: the archive is corrupt (CRC error in {bad!r})")
    except FmuError:
        zf.close()
        raise
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, NotImplementedError, RuntimeError, zlib.error) as exc:
        zf.close()
        raise FmuError(f"{path}: not a valid FMU: the archive is corrupt ({exc})") from None
    return zf


def _read_xml(zf: zipfile.ZipFile, member: str, path: Path) -> ET.Element:
    info = zf.getinfo(member)
    if info.file_size > MAX_XML_BYTES:
        raise FmuError(f"{path}: refused: {member} is larger than {MAX_XML_BYTES // 2 ** 20} MiB")
    raw = zf.read(member)
    if b"<!DOCTYPE" in raw or b"<!ENTITY" in raw or _declares_dtd(raw):
        raise FmuError(f"{path}: refused: {member} declares a DTD or entities (not allowed in FMI)")
    try:
        return ET.fromstring(raw)
    except ET.ParseError as exc:
        raise FmuError(f"{path}: {member} is not well-formed XML ({exc})") from None


class _Dtd(Exception):
    pass


def _declares_dtd(raw: bytes) -> bool:
    """Whether the decoded document declares a DTD or an entity: the parser decodes it (UTF-16, any
    declared encoding), so a DOCTYPE no byte search sees is found too. A document the parser
    cannot read is left to the parse that follows (its error names the problem)."""
    def refuse(*_args):
        raise _Dtd
    p = xml.parsers.expat.ParserCreate()
    p.StartDoctypeDeclHandler = refuse
    p.EntityDeclHandler = refuse
    try:
        p.Parse(raw, True)
    except _Dtd:
        return True
    except (xml.parsers.expat.ExpatError, ValueError, LookupError):
        return False
    return False


def _bool(text) -> bool:
    return str(text).strip().lower() in ("true", "1")


def _start(text, type_: str):
    if text is None:
        return None
    try:
        if type_ in ("Real", "Float64", "Float32"):
            vals = [float(x) for x in text.split()]
            return vals[0] if len(vals) == 1 else tuple(vals)
        if type_ == "Boolean":
            return _bool(text)
        if type_ in ("String",):
            return text
        return int(text.split()[0])
    except (ValueError, IndexError):
        return text


def _units_of_types(root) -> dict[str, str]:
    out = {}
    td = root.find("TypeDefinitions")
    if td is None:
        return out
    for t in td:
        if t.tag == "SimpleType":         # FMI 2: <SimpleType name=...><Real unit=.../></SimpleType>
            for child in t:
                if child.get("unit"):
                    out[t.get("name", "")] = child.get("unit")
        elif t.get("unit"):                # FMI 3: <Float64Type name=... unit=.../>
            out[t.get("name", "")] = t.get("unit")
    return out


def _variables(root, version: int, path: Path) -> list[Variable]:
    mv = root.find("ModelVariables")
    if mv is None:
        raise FmuError(f"{path}: modelDescription.xml has no <ModelVariables>")
    types = _units_of_types(root)
    out = []
    elems = list(mv)
    for sv in elems:
        try:
            if version == 2:
                typed = next((c for c in sv if c.tag in ("Real", "Integer", "Boolean", "String", "Enumeration")), None)
                if typed is None:
                    raise FmuError(f"{path}: variable {sv.get('name')!r} has no type element")
                type_, attrs = typed.tag, typed
                derivative = typed.get("derivative")
                derivative = int(elems[int(derivative) - 1].get("valueReference")) if derivative else None
                variability = sv.get("variability", "continuous")
            else:
                _unsupported_v3(sv, path)
                type_, attrs = sv.tag, sv
                derivative = sv.get("derivative")
                derivative = int(derivative) if derivative is not None else None
                variability = sv.get("variability", "continuous" if type_ in ("Float64", "Float32") else "discrete")
            unit = attrs.get("unit") or types.get(attrs.get("declaredType", ""), "")
            nominal = attrs.get("nominal")
            out.append(Variable(
                name=sv.get("name", ""), vr=int(sv.get("valueReference")), type=type_,
                causality=sv.get("causality", "local"), variability=variability,
                initial=sv.get("initial"), start=_start(attrs.get("start"), type_), unit=unit,
                description=sv.get("description", ""), derivative=derivative,
                nominal=float(nominal) if nominal is not None else None))
        except (TypeError, ValueError, IndexError, AttributeError) as exc:
            raise FmuError(f"{path}: variable {sv.get('name')!r}: unreadable attributes ({exc})") from None
    return out


def _unsupported_v3(sv, path: Path) -> None:
    """Refuse, naming the variable, what the importer cannot run: clocks and clocked variables
    (synchronous clocks need the importer's clock activation), arrays (``<Dimension>``)."""
    name = sv.get("name")
    if sv.tag == "Clock":
        raise FmuError(f"{path}: refused: {name!r} is a Clock variable; clocked FMUs (FMI 3 clocks) are not "
                       f"supported by cosim")
    if sv.get("clocks"):
        raise FmuError(f"{path}: refused: variable {name!r} is clocked (clocks=\"{sv.get('clocks')}\"); clocked "
                       f"FMUs (FMI 3 clocks) are not supported by cosim")
    if sv.find("Dimension") is not None:
        raise FmuError(f"{path}: refused: variable {name!r} is an array (<Dimension>); FMU array variables "
                       f"are not supported by cosim (only scalars)")


def _dependencies(elem) -> tuple[int, ...] | None:
    deps = elem.get("dependencies")
    if deps is None:
        return None
    return tuple(int(x) for x in deps.split())


def _structure(root, version: int, variables: list[Variable], path: Path):
    ms = root.find("ModelStructure")
    states, outputs, deps, indicators = [], [], {}, []
    if ms is None:
        return states, outputs, deps, 0, indicators
    n_ev = 0
    if version == 2:
        vrs = [v.vr for v in variables]
        reals = [v for v in variables]

        def vr_of(index):
            return vrs[int(index) - 1]

        def deps2(elem):
            d = elem.get("dependencies")
            return None if d is None else tuple(vr_of(i) for i in d.split())
        for group, target in (("Derivatives", "der"), ("Outputs", "out")):
            g = ms.find(group)
            if g is None:
                continue
            for u in g.findall("Unknown"):
                vr = vr_of(u.get("index"))
                deps[vr] = deps2(u)
                if target == "der":
                    var = reals[int(u.get("index")) - 1]
                    if var.derivative is None:
                        raise FmuError(f"{path}: derivative {var.name!r} names no state")
                    states.append((var.derivative, vr))
                else:
                    outputs.append(vr)
        n_ev = int(root.get("numberOfEventIndicators", "0") or 0)
    else:
        by_vr = {v.vr: v for v in variables}
        for u in ms:
            vr = int(u.get("valueReference"))
            if u.tag == "ContinuousStateDerivative":
                var = by_vr.get(vr)
                if var is None or var.derivative is None:
                    raise FmuError(f"{path}: ContinuousStateDerivative {vr} names no state")
                states.append((var.derivative, vr))
                deps[vr] = _dependencies(u)
            elif u.tag == "Output":
                outputs.append(vr)
                deps[vr] = _dependencies(u)
            elif u.tag == "EventIndicator":
                n_ev += 1
                indicators.append(vr)
    return states, outputs, deps, n_ev, indicators


def _dae(zf, path: Path) -> Dae | None:
    if DAE_MANIFEST not in zf.namelist():
        return None
    root = _read_xml(zf, DAE_MANIFEST, path)
    ns = ""
    if root.tag.startswith("{"):
        ns = root.tag[:root.tag.index("}") + 1]
    try:
        enable = int(root.find(f"{ns}EnableDAE").get("valueReference"))
        algs = tuple(int(a.get("valueReference")) for a in root.iter(f"{ns}AlgebraicVariable"))
        res = tuple(int(f.get("valueReference")) for f in root.iter(f"{ns}Formulation"))
    except (AttributeError, TypeError, ValueError) as exc:
        raise FmuError(f"{path}: the fmi-ls-dae manifest is unreadable ({exc})") from None
    if len(algs) != len(res):
        raise FmuError(f"{path}: the fmi-ls-dae manifest declares {len(algs)} algebraic variables and "
                       f"{len(res)} residuals (expected as many of each)")
    return Dae(enable, algs, res)


def inspect(path: str | os.PathLike, needs_binary: bool = True) -> FmuInfo:
    """Check an FMU archive and read its model description; raises :class:`FmuError`."""
    path = Path(path)
    with _open(path) as zf:
        names = set(zf.namelist())
        if "modelDescription.xml" not in names:
            raise FmuError(f"{path}: not a valid FMU: no modelDescription.xml at the archive's top level")
        root = _read_xml(zf, "modelDescription.xml", path)
        if root.tag != "fmiModelDescription":
            raise FmuError(f"{path}: modelDescription.xml's root is <{root.tag}> (expected <fmiModelDescription>)")
        version = _fmi_version(root, path)
        interfaces = _interfaces(root, version, path)
        if needs_binary:
            _check_binaries(interfaces, names, version, path)
        variables = _variables(root, version, path)
        try:
            states, outputs, deps, n_ev, indicators = _structure(root, version, variables, path)
        except (TypeError, ValueError, IndexError, KeyError, AttributeError) as exc:
            raise FmuError(f"{path}: modelDescription.xml: unreadable <ModelStructure> ({type(exc).__name__}: {exc})") from None
        units = _unit_definitions(root, path)
        for v in variables:
            if v.unit and v.unit not in units:
                raise FmuError(f"{path}: variable {v.name!r} has unit {v.unit!r}, which <UnitDefinitions> "
                               f"does not define")
        tol = _tolerance(root)
        dae = _dae(zf, path)
        token = root.get("guid" if version == 2 else "instantiationToken", "")
        info = FmuInfo(path, version, root.get("modelName", ""), token, interfaces, variables, units,
                       states, outputs, n_ev, deps, dae, tol, indicator_vrs=indicators,
                       default_experiment=_default_experiment(root),
                       generation_tool=root.get("generationTool", ""))
    vrs = {v.vr for v in variables if v.is_real}
    for s, d in states:
        if s not in vrs or d not in vrs:
            raise FmuError(f"{path}: state {s} or derivative {d} is not a real variable")
    return info


def _fmi_version(root, path: Path) -> int:
    """2 or 3 from the root's fmiVersion; anything else is refused."""
    text = root.get("fmiVersion", "")
    if text == "2.0":
        return 2
    if text == "3.0":
        return 3
    raise FmuError(f"{path}: refused: FMI version {text or '(none)'!r} is not supported "
                   f"(FMI 2.0 and 3.0 are: fmiVersion exactly \"2.0\" or \"3.0\"; pre-releases and FMI 1.0 are not)")


def _binary_folder(version: int) -> str:
    """This platform's folder under ``binaries/`` in an FMI ``version`` archive."""
    f2, f3 = platform_folders()
    return f2 if version == 2 else f3


def _interfaces(root, version: int, path: Path) -> dict[str, Interface]:
    """The ModelExchange and CoSimulation interfaces the description declares (at least one)."""
    folder = _binary_folder(version)
    interfaces = {}
    for kind in ("ModelExchange", "CoSimulation"):
        el = root.find(kind)
        if el is None:
            continue
        ident = el.get("modelIdentifier", "")
        if not ident or "/" in ident or "\\" in ident or ident.startswith("."):
            raise FmuError(f"{path}: {kind} modelIdentifier {ident!r} is not a plain file name")
        dd = el.get("providesDirectionalDerivatives" if version == 3 else "providesDirectionalDerivative")
        interfaces[kind] = Interface(
            kind, ident, _bool(dd or "false"), _bool(el.get("needsCompletedIntegratorStep", "false")),
            _bool(el.get("canGetAndSetFMUState" if version == 3 else "canGetAndSetFMUstate", "false")),
            _bool(el.get("canHandleVariableCommunicationStepSize", "false")),
            f"binaries/{folder}/{ident}{library_suffix()}")
    if not interfaces:
        if root.find("ScheduledExecution") is not None:
            raise FmuError(f"{path}: refused: the FMU declares only ScheduledExecution (clocked scheduled "
                           f"execution), which cosim does not support (it runs ModelExchange and CoSimulation)")
        raise FmuError(f"{path}: the FMU declares neither ModelExchange nor CoSimulation")
    return interfaces


def _check_binaries(interfaces: dict[str, Interface], names: set[str], version: int, path: Path) -> None:
    """Refuse an archive without this platform's binary for every interface, saying what it has."""
    for itf in interfaces.values():
        if itf.binary in names:
            continue
        platforms = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2
                            and n.split("/")[1]})
        if platforms:
            raise FmuError(f"{path}: refused: no binary for this platform ({_binary_folder(version)}): the FMU has "
                           f"binaries for {', '.join(platforms)} only (expected {itf.binary})")
        sources = any(n.startswith("sources/") for n in names)
        raise FmuError(f"{path}: refused: the binary {itf.binary} is missing"
                       + (" (a source-only FMU: compile it first, e.g. fmpy compile)" if sources else ""))


def _unit_definitions(root, path: Path) -> dict[str, BaseUnit | None]:
    """<UnitDefinitions>: unit name -> its SI base unit (None when it declares none)."""
    units: dict[str, BaseUnit | None] = {}
    ud = root.find("UnitDefinitions")
    for u in (ud.findall("Unit") if ud is not None else ()):
        bu = u.find("BaseUnit")
        try:
            units[u.get("name", "")] = None if bu is None else BaseUnit(
                tuple((k, int(bu.get(k))) for k in _SI_BASE if bu.get(k) not in (None, "0")),
                float(bu.get("factor", "1")), float(bu.get("offset", "0")))
        except ValueError as exc:
            raise FmuError(f"{path}: unit {u.get('name')!r}: unreadable <BaseUnit> ({exc})") from None
    return units


def _tolerance(root) -> float | None:
    """The <DefaultExperiment> tolerance, or None when absent or unreadable."""
    de = root.find("DefaultExperiment")
    tol = de.get("tolerance") if de is not None else None
    try:
        return float(tol) if tol else None
    except ValueError:
        return None


def _default_experiment(root) -> tuple[float | None, float | None, float | None]:
    """The <DefaultExperiment>'s (startTime, stopTime, stepSize), each None when absent or not finite."""
    de = root.find("DefaultExperiment")
    out = []
    for key in ("startTime", "stopTime", "stepSize"):
        try:
            x = float(de.get(key)) if de is not None and de.get(key) else None
        except ValueError:
            x = None
        out.append(x if x is not None and math.isfinite(x) else None)
    return tuple(out)


def extract(info: FmuInfo, dest: str | os.PathLike) -> Path:
    """Unpack the checked archive into ``dest`` (regular files and folders only, every path
    checked to stay inside ``dest``); returns ``dest``."""
    dest = Path(dest).resolve()
    with _open(info.path) as zf:
        for member in zf.infolist():
            target = (dest / member.filename).resolve()
            if dest != target and dest not in target.parents:
                raise FmuError(f"{info.path}: refused: the entry {member.filename!r} escapes its folder")
            if member.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            with zf.open(member) as src, open(target, "wb") as out:
                while chunk := src.read(1 << 20):
                    out.write(chunk)
    return dest

"""The scene component ``type = "fmu"``: an FMU (FMI 2.0 or 3.0) inside the scene.

::

    [components.valve]
    type = "fmu"
    params = { path = "valve.fmu", interface = "ModelExchange",      # or "CoSimulation", "auto"
               parameters = { snap_pressure = "22 kPa" },            # FMU parameters / start values
               nominals = { mass_flow = 1e-5 },                      # typical magnitudes (SI)
               outputs = ["mass_flow"],                              # real outputs to use (default: all)
               communication_step = "1 ms" }                         # Co-Simulation only

Model Exchange: the FMU's continuous states join the DAE's states, its real outputs become
algebraic variables of the component (``z = y(t, x, u)``), the algebraic variables of an
fmi-ls-dae FMU become algebraics with the FMU's residuals as their rows; its event indicators join
IDA's root functions and its time events are stop times (cosim_block.next_time). The Jacobian
block comes from the FMU's directional derivatives when ``providesDirectionalDerivative(s)`` is
declared (read from the XML here), otherwise from finite differences over the block's own
dependencies. Co-Simulation: a sampled component; its outputs are algebraics held between
communication points, the step at ``t_k`` runs with the inputs sampled at ``t_k``.

Variables are named as in the FMU; units come from ``modelDescription.xml`` (``<BaseUnit>`` or
the unit's name) and everything inside cosim is SI: a variable in kPa is scaled by 1000 at the
boundary. Real inputs that no connection feeds keep their start values. Every FMI type but String
crosses the boundary with its own getter and setter: discrete outputs (integers, Booleans,
enumerations, discrete Float64) are algebraics held between events, discrete inputs are set in
event mode (me_block.c).

Safety: the archive and its model description are checked (cosim.fmi.importer.archive) when the scene is
loaded; native code is loaded only when the scene is assembled for solving, and an FMU runs with
the user's rights.
"""

from __future__ import annotations

import ctypes
import difflib
import math
import shutil
import tempfile
import warnings
import weakref
from dataclasses import dataclass, field
from pathlib import Path

from cosim.core import units
from cosim.compiler.assembly import EventInfo
from cosim.solver.blocks import BlockError, BlockSpec, ExternalBlock, _Block
from cosim.core.component import Input, Var, param
from cosim.fmi.importer import INSTALL_HINT, fmpy_available, native, worker
from cosim.fmi.importer.archive import FmuError, FmuInfo, Variable, extract, inspect
from cosim.fmi.importer.fmpy_block import FmpyBlock, instantiate

INTERFACES = ("auto", "ModelExchange", "CoSimulation")
#: where the FMU's code runs: "auto" (in a worker process unless cosim exported the FMU), "process", "inline"
ISOLATIONS = ("auto", "process", "inline")
MIN_STEP = 1e-6   # s: the shortest communication step (each point is a solver restart; 1e6 per simulated second)
SETTABLE_CAUSALITIES = ("parameter", "structuralParameter")
TIME_ROW = "fmu_time"   # the one unknown of an FMU the DAE carries nothing of


@dataclass(frozen=True, kw_only=True)
class FmuParams:
    path: str = param("", unit="", doc="path of the .fmu archive (relative to the working folder)")
    interface: str = param("auto", unit="", doc="FMI interface to use", choices=INTERFACES)
    communication_step: float = param(0.0, unit="s", nonnegative=True, structural=True,
                                      doc="communication step of a Co-Simulation FMU (required for it)")
    parameters: tuple = param((), unit="", structural=True, doc="(name, value in the FMU's own unit) pairs set before initialisation")
    nominals: tuple = param((), unit="", structural=True, doc="(variable, typical magnitude in SI) pairs")
    outputs: tuple = param((), unit="", structural=True, doc="the real outputs to bring into the DAE (empty: all)")
    max_event_iterations: int = param(100, unit="1", positive=True, structural=True,
                                      doc="cap on the rounds of the event iteration after an event")
    isolation: str = param("auto", unit="", structural=True, choices=ISOLATIONS,
                           doc="where the FMU's code runs: a worker process, inline (trusted), or auto "
                               "(a worker unless cosim exported the FMU)")


@dataclass
class Layout:
    """What both block paths (me_block.c and FmpyBlock) need: value references by role, the SI
    scale of every dependency, the parameters set before initialisation."""
    cs: bool
    vr_x: list
    vr_der: list
    vr_out: list
    vr_alg: list
    vr_res: list
    vr_in: list
    nz: int
    has_dd: bool
    max_iter: int
    scale: list
    hold_vr: list = field(default_factory=list)
    hold: list = field(default_factory=list)
    real_vr: list = field(default_factory=list)
    real: list = field(default_factory=list)
    int_vr: list = field(default_factory=list)
    ints: list = field(default_factory=list)
    bool_vr: list = field(default_factory=list)
    bools: list = field(default_factory=list)
    tolerance: float | None = None
    step: float = 0.0
    mask: list = field(default_factory=list)      # n_rows x n_dep column-major: entries ModelStructure allows
    typical: list = field(default_factory=list)   # per dependency: the scale of its FD perturbation (SI)
    out_names: list = field(default_factory=list)
    vr_tout: list = field(default_factory=list)   # typed outputs (rows after the algebraics) ...
    tout_type: list = field(default_factory=list)  # ... their type codes (native.TYPES)
    tout_disc: list = field(default_factory=list)  # ... 1: discrete, held between events
    vr_tin: list = field(default_factory=list)    # typed inputs (after the real inputs), likewise
    tin_type: list = field(default_factory=list)
    tin_disc: list = field(default_factory=list)
    stop_time: float | None = None                 # the experiment's stop time, for the FMU's setup
    time_row: bool = False                         # the FMU's time as the one unknown (nothing else carried)


def type_code(version: int, type_: str) -> int | None:
    """me_block.c's code of an FMI type (native.TYPES); None for what the DAE cannot carry
    (String, Binary). An FMI 3 Enumeration is an Int64, an FMI 2 Integer or Enumeration an int."""
    if version == 2:
        return {"Real": 0, "Integer": 6, "Enumeration": 6, "Boolean": 10}.get(type_)
    if type_ == "Enumeration":
        return native.TYPES.index("Int64")
    return native.TYPES.index(type_) if type_ in native.TYPES else None


def _batched(v: Variable) -> bool:
    """A continuous Float64: read and set in batches on every residual (the others are typed)."""
    return v.type in ("Real", "Float64") and v.variability == "continuous"


def _split(variables: list[Variable]) -> tuple[list[Variable], list[Variable]]:
    """(the batched, the typed) of a list of variables, in order."""
    return [v for v in variables if _batched(v)], [v for v in variables if not _batched(v)]


def _settings_layout(s: dict) -> dict:
    """The Layout fields of the parameters set before initialisation, by type."""
    return dict(real_vr=[vr for vr, _ in s["real"]], real=[x for _, x in s["real"]],
                int_vr=[vr for vr, _ in s["int"]], ints=[x for _, x in s["int"]],
                bool_vr=[vr for vr, _ in s["bool"]], bools=[x for _, x in s["bool"]])


def _typed_layout(version: int, outs: list[Variable], ins: list[Variable]) -> dict:
    """The Layout fields of the typed outputs and wired typed inputs: references, type codes, and
    whether each is discrete."""
    def disc(vs):
        return [int(v.variability != "continuous") for v in vs]
    return dict(vr_tout=[v.vr for v in outs], tout_type=[type_code(version, v.type) for v in outs],
                tout_disc=disc(outs), vr_tin=[v.vr for v in ins], tin_type=[type_code(version, v.type) for v in ins],
                tin_disc=disc(ins))


def si_unit(info: FmuInfo, var: Variable) -> tuple[str, float]:
    """(unit of the cosim variable, SI per FMU unit) for an FMU variable."""
    name = var.unit
    if not name:
        return "1", 1.0
    base = info.units.get(name)
    if base is not None:
        if base.offset != 0.0:
            raise FmuError(f"{info.path}: variable {var.name!r} has unit {name!r} with an offset "
                           f"({base.offset:g}); only units without offset can cross the FMU's boundary")
        si = "*".join(k if e == 1 else f"{k}^{e}" for k, e in base.exponents) or "1"
        if base.factor == 1.0:
            try:   # keep the FMU's own name when it is this very SI unit
                if units.same_dimension(name, si) and units.to_si(f"1 {name}", si) == 1.0:
                    return name, 1.0
            except Exception:
                pass
        return si, base.factor
    try:
        ureg = units.registry()
        q = ureg.Quantity(1.0, name)
        if not q._is_multiplicative:   # degC and the like
            raise FmuError(f"{info.path}: variable {var.name!r} has unit {name!r} with an offset; "
                           f"only units without offset can cross the FMU's boundary")
        b = q.to_base_units()
        factor = float(b.magnitude)
        if factor == 1.0:
            return name, 1.0
        return str(b.units).replace(" ** ", "^").replace(" ", "") or "1", factor
    except FmuError:
        raise
    except Exception:
        raise FmuError(f"{info.path}: variable {var.name!r} has unit {name!r}, which has no <BaseUnit> "
                       f"and is not a unit cosim knows") from None


class FmuComponent(ExternalBlock):
    """An FMU as a component (see the module docstring)."""

    type_name = "fmu"
    Params = FmuParams

    def __init__(self, name: str, params=None, environment=None):
        super().__init__(name, params, environment)
        p = self.params
        if not p.path:
            raise FmuError(f"component '{name}': no FMU path given (params.path)")
        self.info = inspect(Path(p.path))
        kind = p.interface
        if kind == "auto":
            kind = "ModelExchange" if "ModelExchange" in self.info.interfaces else "CoSimulation"
        self.itf = self.info.interface(kind)
        self.cs = kind == "CoSimulation"
        if self.cs and not (MIN_STEP <= p.communication_step < math.inf):
            raise FmuError(f"component '{name}': a Co-Simulation FMU needs communication_step of at least "
                           f"{MIN_STEP:g} s (got {p.communication_step!r})")
        self._held: dict[str, float] = {}
        self.stop_time: float | None = None   # set by the assembly's experiment, when it knows it
        self._declare()
        if self.itf.needs_completed_integrator_step and not self.cs:
            warnings.warn(f"component '{name}': the FMU declares needsCompletedIntegratorStep, which cosim does not "
                          f"call (step events inside the FMU are not detected; state and time events are)",
                          RuntimeWarning, stacklevel=2)

    # -- declarations from the model description ------------------------------------------------
    def _declare(self):
        info = self.info
        self._scale: dict[str, float] = {}
        state_vrs = [s for s, _ in info.states] if not self.cs else []
        dae = info.dae if not self.cs else None
        alg_vrs = list(dae.algebraic_vrs) if dae else []
        carried = [v for v in info.variables if type_code(info.fmi_version, v.type) is not None]
        self.state_vars = [info.real(s) for s in state_vrs]
        outs = self._chosen_outputs([v for v in carried if v.causality == "output" and v.vr not in state_vrs
                                     and not (v.is_real and v.vr in alg_vrs)])
        self.output_vars, self.typed_out_vars = _split(outs)
        self.alg_vars = [info.real(a) for a in alg_vrs]
        self.input_vars, self.typed_in_vars = _split([v for v in carried if v.causality == "input"])
        self.states = tuple(self._var(v) for v in self.state_vars)
        self.algebraics = tuple(self._var(v) for v in (*self.output_vars, *self.alg_vars, *self.typed_out_vars))
        self.time_row = not (self.states or self.algebraics)
        if self.time_row:   # the FMU still runs (its events act, rows are recorded): its time is the unknown
            self._scale[TIME_ROW] = 1.0
            self.algebraics = (Var(TIME_ROW, "s", "the FMU's time (the FMU has no state or output the DAE "
                                   "carries)", 1.0),)
        self.inputs = tuple(self._input(v) for v in (*self.input_vars, *self.typed_in_vars))
        self._check_nominals()
        self._settings = self._parameters()

    def _var(self, v: Variable) -> Var:
        """The cosim variable of an FMU state, output or algebraic (SI unit, nominal; its scale noted)."""
        unit, factor = si_unit(self.info, v)
        self._scale[v.name] = factor
        nom = dict(self.params.nominals).get(v.name)
        if nom is None:   # the FMU's nominal, else |start|, else 1 (in its unit), always finite and > 0
            nom = next((abs(float(x)) for x in (v.nominal, v.start)
                        if isinstance(x, float) and math.isfinite(x) and x != 0.0), 1.0) * factor
        return Var(v.name, unit, _described(v, "variable"), float(nom))

    def _input(self, v: Variable) -> Input:
        """The cosim input of an FMU input (SI unit, its start value as the default; its scale noted)."""
        unit, factor = si_unit(self.info, v)
        self._scale[v.name] = factor
        start = float(v.start) * factor if isinstance(v.start, (int, float)) else 0.0
        return Input(v.name, unit, _described(v, "input"), default=start)

    def _chosen_outputs(self, outputs: list[Variable]) -> list[Variable]:
        """The outputs the scene's ``outputs`` names (all when it names none)."""
        chosen = list(self.params.outputs)
        if not chosen:
            return outputs
        names = [v.name for v in outputs]
        for key in chosen:
            if key not in names:
                v = self.info.by_name.get(key)
                what = (f"a {v.type} output (not carried by the DAE)" if v is not None and v.causality == "output"
                        else "not an output of the FMU")
                raise FmuError(f"component '{self.name}': outputs names {key!r}, which is {what} "
                               f"({_near(key, names)})")
        return [v for v in outputs if v.name in chosen]

    def _check_nominals(self) -> None:
        """Every variable the scene's ``nominals`` names is one of the component's."""
        names = [v.name for v in (*self.states, *self.algebraics)]
        for key, _ in self.params.nominals:
            if key not in names:
                raise FmuError(f"component '{self.name}': nominals names {key!r}, which is not a state, output "
                               f"or algebraic variable of the FMU ({_near(key, names)})")

    def _parameters(self):
        """The scene's parameter values by type, in the FMU's own units."""
        out = {"real": [], "int": [], "bool": []}
        names = [v.name for v in self.info.variables if self._settable(v)]
        for key, value in self.params.parameters:
            v = self.info.by_name.get(key)
            if v is None or not self._settable(v):
                raise FmuError(f"component '{self.name}': parameters names {key!r}, which is not a parameter or "
                               f"start value of the FMU ({_near(key, names)})")
            if v.is_real:
                base = self.info.units.get(v.unit)
                unit, factor = si_unit(self.info, v) if v.unit else ("1", 1.0)
                try:
                    si = units.to_si(value, unit)
                except units.UnitProblem as exc:
                    raise FmuError(f"component '{self.name}': parameters.{key}: {exc}") from None
                offset = base.offset if base is not None else 0.0
                out["real"].append((v.vr, (si - offset) / factor))
            elif v.type == "Boolean":
                if not isinstance(value, bool):
                    raise FmuError(f"component '{self.name}': parameters.{key}: {value!r}: expected true or false")
                out["bool"].append((v.vr, int(value)))
            elif v.type in ("Integer", "Int32", "Enumeration"):
                if isinstance(value, bool) or not isinstance(value, int):
                    raise FmuError(f"component '{self.name}': parameters.{key}: {value!r}: expected an integer")
                out["int"].append((v.vr, int(value)))
            else:
                raise FmuError(f"component '{self.name}': parameters.{key}: type {v.type} cannot be set from a scene")
        if self.info.dae is not None and not self.cs:
            out["bool"].append((self.info.dae.enable_vr, 1))
        return out

    @staticmethod
    def _settable(v: Variable) -> bool:
        if v.causality in SETTABLE_CAUSALITIES:
            return v.variability != "constant"
        return v.causality in ("local", "output", "input") and v.initial in ("exact", "approx") and v.start is not None

    def nominal(self, var: str) -> float:
        for v in (*self.states, *self.algebraics):
            if v.name == var:
                return v.nominal
        raise KeyError(var)

    def initial(self):
        out = {}
        for v in (*self.state_vars, *self.output_vars, *self.alg_vars, *self.typed_out_vars):
            start = float(v.start) if isinstance(v.start, (int, float)) else 0.0
            for vr, value in self._settings["real"]:
                if vr == v.vr:
                    start = value
            out[v.name] = self._scale[v.name] * start
        if self.time_row:
            out[TIME_ROW] = 0.0   # the start hook writes t0
        return out

    # -- the block ------------------------------------------------------------------------------
    def constant_input(self, name: str, value: float) -> None:
        """An input no connection feeds (called by the assembly): held at ``value`` [SI]."""
        self._held[name] = value

    def layout(self, held: dict[str, float]) -> Layout:
        info = self.info
        wired = [v for v in self.input_vars if v.name not in held]
        twired = [v for v in self.typed_in_vars if v.name not in held]
        sc = self._scale
        scale = [sc[v.name] for v in (*self.state_vars, *self.output_vars, *self.alg_vars, *self.typed_out_vars)]
        scale += [1.0] * self.time_row + [sc[v.name] for v in (*wired, *twired)]
        s = self._settings
        by_name = {v.name: v for v in (*self.input_vars, *self.typed_in_vars)}
        held = {k: x for k, x in held.items() if by_name[k].type in ("Real", "Float64")}   # others keep their start
        mask, typical = self._dependency_mask(wired, twired)
        return Layout(
            **_typed_layout(info.fmi_version, self.typed_out_vars, twired), stop_time=self.stop_time,
            time_row=self.time_row,
            mask=mask, typical=typical, out_names=[v.name for v in self.output_vars],
            cs=self.cs, vr_x=[v.vr for v in self.state_vars],
            vr_der=[d for st, d in info.states] if not self.cs else [],
            vr_out=[v.vr for v in self.output_vars], vr_alg=[v.vr for v in self.alg_vars],
            vr_res=list(info.dae.residual_vrs) if (info.dae and not self.cs) else [],
            vr_in=[v.vr for v in wired], nz=0 if self.cs else info.n_event_indicators,
            has_dd=self.itf.provides_directional_derivatives and not self.cs,
            max_iter=int(self.params.max_event_iterations), scale=scale,
            hold_vr=[by_name[k].vr for k in held], hold=[held[k] / sc[k] for k in held],
            **_settings_layout(s),
            tolerance=None, step=float(self.params.communication_step))

    def _dependency_mask(self, wired, twired=()):
        """Which Jacobian entries may be nonzero (ModelStructure's dependencies; all for an fmi-ls-dae
        FMU, whose DAE-mode dependencies live in its manifest) and each dependency's typical size.
        A discrete (held) output's row and a discrete input's column hold nothing but the identity."""
        info = self.info
        outs = (*self.output_vars, *self.alg_vars, *self.typed_out_vars)
        knowns = [v.vr for v in (*self.state_vars, *outs)] + [None] * self.time_row
        knowns += [v.vr for v in (*wired, *twired)]
        nx, nout, nalg = len(self.state_vars), len(self.output_vars), len(self.alg_vars)
        nr = nx + nout + nalg + len(self.typed_out_vars) + self.time_row
        rows = [d for _, d in info.states] if not self.cs else []
        rows += [v.vr for v in self.output_vars] + [None] * nalg + [v.vr for v in self.typed_out_vars]
        held = [False] * (nx + nout + nalg) + [v.variability != "continuous" for v in self.typed_out_vars]
        held += [True] * self.time_row
        held += [False] * len(wired) + [v.variability != "continuous" for v in twired]
        own = set(range(nx, nx + nout)) | set(range(nx + nout + nalg, nr))   # outputs: only in their own row
        mask = []
        for d, known in enumerate(knowns):
            for k in range(nr):
                if k == d:                          # cj on a state, the identity on an output
                    allowed = True
                elif self.cs or d in own or held[d] or held[k]:
                    allowed = False
                elif info.dae is not None or nx + nout <= k < nx + nout + nalg:
                    allowed = True
                else:
                    declared = info.dependencies.get(rows[k])
                    allowed = declared is None or known in declared
                mask.append(int(allowed))
        typical = []
        for v in (*self.state_vars, *outs):
            typical.append(float(self.nominal(v.name)))
        typical += [1.0] * self.time_row
        for v in (*wired, *twired):
            typical.append(self._scale[v.name] * next((abs(float(x)) for x in (v.nominal, v.start)
                                                       if isinstance(x, float) and math.isfinite(x) and x != 0.0), 1.0))
        return mask, typical

    def block_spec(self, rows, deps, number: int) -> BlockSpec:
        if not fmpy_available():
            raise BlockError(f"component '{self.name}' is an FMU: {INSTALL_HINT}")
        held, self._held = self._held, {}
        try:
            return self._block_spec(rows, deps, number, held)
        except FmuError as exc:
            raise BlockError(str(exc)) from None

    def isolated(self) -> bool:
        """Whether the FMU's code runs in a worker process (``isolation``; auto: unless cosim made it)."""
        mode = self.params.isolation
        if mode == "auto":
            return not self.info.generation_tool.startswith("cosim ")
        return mode == "process"

    def _where(self, folder: str) -> dict:
        return dict(version=self.info.fmi_version, token=self.info.token, kind=self.itf.kind,
                    identifier=self.itf.model_identifier, folder=folder, name=self.name, path=str(self.info.path))

    def _block_spec(self, rows, deps, number, held):
        L = self.layout(held)
        if len(deps) != len(L.scale):
            raise FmuError(f"component '{self.name}': {len(deps)} dependencies, the FMU layout has {len(L.scale)}")
        tmp = tempfile.mkdtemp(prefix="cosim-fmu-")
        if self.isolated():
            return self._isolated_spec(rows, deps, number, L, tmp)
        try:
            extract(self.info, tmp)
            fmu = instantiate(self._where(tmp))
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        keep: dict = {}
        try:
            ptr = native.create(L, fmu, self.info.fmi_version, keep)
        except BaseException:
            _release(fmu, tmp)
            raise
        spec = self._spec(ptr, rows, deps, number, L, keep, native.library())
        keep["fmu"] = fmu
        spec.python = FmpyBlock(fmu, L, self.info.fmi_version)
        weakref.finalize(spec, _release, fmu, tmp)
        return spec

    def _isolated_spec(self, rows, deps, number, L, tmp):
        """The block in a worker process: the driver calls isolation.c's proxy."""
        nr, nd = len(rows), len(deps)
        label = f"FMU '{self.name}' ({self.info.path.name})"   # the messages' subject
        try:
            extract(self.info, tmp)
            w = worker.Worker(dict(folder=tmp, instance=self._where(tmp), layout=L, version=self.info.fmi_version),
                              nd, max(nr * nd, nr, L.nz + 1), label, tmp)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        try:
            ptr = w.proxy(nr, nd, self.info.fmi_version)
        except BaseException:
            _release_worker(w, tmp)
            raise
        spec = self._spec(ptr, rows, deps, number, L, {"worker": w}, worker.library())
        spec.python = worker.PythonProxy(spec._struct, L, nr, nd, int(spec._struct.n_ev))
        weakref.finalize(spec, _release_worker, w, tmp)
        return spec

    def _spec(self, ptr, rows, deps, number, L, keep, lib) -> BlockSpec:
        struct = ctypes.cast(ptr, ctypes.POINTER(_Block)).contents
        keep["rows"] = (ctypes.c_int * len(rows))(*rows)
        keep["deps"] = (ctypes.c_int * len(deps))(*deps)
        struct.rows = ctypes.addressof(keep["rows"])
        struct.dep = ctypes.addressof(keep["deps"])
        keep["address"] = ptr
        spec = BlockSpec(self.name, list(rows), list(deps), int(struct.n_ev), _struct=struct, _lib=lib, _keep=keep)
        names = self._indicator_names()
        spec.events = [EventInfo(self.name, names[i], 0, -1, (), -1, number) for i in range(L.nz)]
        spec.events.append(EventInfo(self.name, "communication_point" if self.cs else "time_event", 0, -1, (), -1,
                                     number, math.inf))
        return spec

    def _indicator_names(self) -> list[str]:
        """FMI 3 names its event indicators (variables); FMI 2 only counts them."""
        names = [self.info.real(vr).name if vr in self.info.by_vr else "" for vr in self.info.indicator_vrs]
        return [names[i] if i < len(names) and names[i] else f"indicator{i}"
                for i in range(self.info.n_event_indicators)]

    def summary(self, result) -> list[str]:
        return []

    @staticmethod
    def from_scene(name, table, key, problems, environment):
        return from_scene(name, table, key, problems, environment)


def _described(v: Variable, role: str) -> str:
    """A variable's description, with its FMI type when it is not a continuous Float64 (the
    results keep every column as a float: the description says what it was)."""
    text = v.description or f"FMU {role} {v.name}"
    if _batched(v) or v.causality == "local":
        return text
    kind = "discrete, held between events" if v.variability != "continuous" else "continuous"
    return f"{text} (FMI {v.type}, {kind})"


def _near(key, names) -> str:
    close = difflib.get_close_matches(key, names, n=1)
    shown = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
    return (f"did you mean {close[0]!r}? " if close else "") + f"known: {shown or 'none'}"


def _release(fmu, folder):
    try:
        fmu.freeInstance()
    except Exception:
        pass
    shutil.rmtree(folder, ignore_errors=True)


def _release_worker(w, folder):
    w.close()
    shutil.rmtree(folder, ignore_errors=True)


# -- the scene loader's hook --------------------------------------------------------------------------

def _scene_values(table: dict, key: str, problems: list) -> dict:
    """The FmuParams fields of an FMU's scene table, each checked; a problem for each bad one."""
    allowed = [f for f in FmuParams.__dataclass_fields__]
    for k in table:
        if k not in allowed:
            problems.append((f"{key}.{k}", f"unknown key ({_near(k, allowed)})"))
    values: dict = {}
    path = table.get("path")
    if not isinstance(path, str) or not path:
        problems.append((f"{key}.path", f"required: the path of the .fmu archive (got {path!r})"))
    else:
        values["path"] = path
    itf = table.get("interface", "auto")
    if itf not in INTERFACES:
        problems.append((f"{key}.interface", f"{itf!r}: expected one of {', '.join(map(repr, INTERFACES))}"))
    values["interface"] = itf
    if "communication_step" in table:
        h = _communication_step(table["communication_step"], key, problems)
        if h is not None:
            values["communication_step"] = h
    for tkey in ("parameters", "nominals"):
        sub = table.get(tkey, {})
        if not isinstance(sub, dict):
            problems.append((f"{key}.{tkey}", f"expected a table of name = value, got {sub!r}"))
            continue
        values[tkey] = _nominals(sub, key, problems) if tkey == "nominals" else tuple(sub.items())
    outs = table.get("outputs", [])
    if not isinstance(outs, list) or not all(isinstance(o, str) for o in outs):
        problems.append((f"{key}.outputs", f"{outs!r}: expected a list of output names"))
    else:
        values["outputs"] = tuple(outs)
    iso = table.get("isolation", "auto")
    if iso not in ISOLATIONS:
        problems.append((f"{key}.isolation", f"{iso!r}: expected one of {', '.join(map(repr, ISOLATIONS))} "
                         f"(where the FMU's code runs)"))
    values["isolation"] = iso
    mi = table.get("max_event_iterations", 100)
    if isinstance(mi, bool) or not isinstance(mi, int) or mi < 1:
        problems.append((f"{key}.max_event_iterations", f"{mi!r}: expected a positive integer"))
    else:
        values["max_event_iterations"] = mi
    return values


def _communication_step(raw, key: str, problems: list) -> float | None:
    """The communication step in s (at least MIN_STEP), or None with a problem."""
    try:
        h = units.to_si(raw, "s")
        if not (h >= MIN_STEP and math.isfinite(h)):
            raise units.UnitProblem(f"{raw!r} must be a finite time of at least "
                                    f"{MIN_STEP:g} s (every communication point restarts the solver)")
        return h
    except units.UnitProblem as exc:
        problems.append((f"{key}.communication_step", str(exc)))
        return None


def _nominals(sub: dict, key: str, problems: list) -> tuple:
    """(variable, positive SI number) pairs of the scene's ``nominals``; a problem for each bad one."""
    pairs = []
    for k, v in sub.items():
        try:
            x = units.to_si(v, "1") if isinstance(v, (int, float)) and not isinstance(v, bool) else None
        except units.UnitProblem:
            x = None
        if x is None or not (x > 0 and math.isfinite(x)):
            problems.append((f"{key}.nominals.{k}", f"{v!r}: expected a positive number (SI)"))
        else:
            pairs.append((k, float(x)))
    return tuple(pairs)


def from_scene(name: str, table, key: str, problems: list, environment) -> FmuComponent | None:
    """Build the component from its scene table (``components.NAME.params``), adding problems."""
    if not fmpy_available():
        problems.append((f"{key.removesuffix('.params')}.type", f"'fmu': {INSTALL_HINT}"))
        return None
    if not isinstance(table, dict):
        problems.append((key, f"expected a table of FMU settings, got {table!r}"))
        return None
    before = len(problems)
    values = _scene_values(table, key, problems)
    if len(problems) > before:
        return None
    try:
        return FmuComponent(name, FmuParams(**values), environment)
    except FmuError as exc:
        problems.append((f"{key}.path" if "path" in values else key, str(exc)))
        return None

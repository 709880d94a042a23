"""Generate a component's C variable table and its FMI 2.0 / 3.0 model descriptions from variables.toml.

Each component folder holds one ``variables.toml``: the single source of truth for
its variables (name, value reference, type, causality, variability, unit, display
unit, start, bounds, description). From it this module writes

* ``model_variables.h``: the ``ModelData`` struct the component's C code uses
  through ``M(field)``, its start values, and the value-reference table the shared
  FMI layer dispatches get/set calls through;
* ``modelDescription.xml`` for FMI 2.0 and for FMI 3.0;
* ``buildDescription.xml`` so that ``fmpy compile`` can rebuild the binary.

Schema of variables.toml::

    [model]
    name = "InverseKinematics"          # model identifier
    description = "..."
    include = ["../common/geometry.toml"]  # optional: variables shared by several models

    [[variable]]
    field = "leg_length"                # C field in ModelData
    name = "leg[{i}].length"            # FMI name; {i} is 1-based for arrays
    size = 6                            # optional: an array of scalars
    vr = 100                            # first value reference (vr + i - 1)
    type = "Float64"                    # Float64 | Int32 | Boolean
    causality = "output"                # parameter | input | output | local
    variability = "continuous"          # optional: default by causality/type
    unit = "m"                          # optional, Float64 only (see UNITS)
    start = 1.0                         # scalar or list (size entries)
    start_deg = 20.0                    # instead of start, for unit = "rad"
    min = 0.0                           # optional
    max = 2.0                           # optional
    description = "..."

Value reference 0 is reserved for ``time`` (the independent variable of the FMI 3.0
model description; FMI 2.0 leaves it implicit).
"""

from __future__ import annotations

import hashlib
import math
import tomllib
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

__all__ = ["UNITS", "Variable", "Component", "load_component", "generate_header",
           "model_description_xml", "build_description_xml", "instantiation_token"]

#: unit name -> (SI base exponents, display units {name: factor}); display = factor * value
UNITS = {
    "m": ({"m": 1}, {"mm": 1000.0}),
    "m/s": ({"m": 1, "s": -1}, {"mm/s": 1000.0}),
    "m/s2": ({"m": 1, "s": -2}, {"mm/s2": 1000.0}),
    "rad": ({"rad": 1}, {"deg": 180.0 / math.pi}),
    "rad/s": ({"rad": 1, "s": -1}, {"deg/s": 180.0 / math.pi}),
    "rad/s2": ({"rad": 1, "s": -2}, {"deg/s2": 180.0 / math.pi}),
    "s": ({"s": 1}, {"ms": 1000.0}),
    "1/s": ({"s": -1}, {}),
    "1/m": ({"m": -1}, {"1/mm": 0.001}),
    "kg": ({"kg": 1}, {}),
    "N": ({"kg": 1, "m": 1, "s": -2}, {}),
    "N.s/m": ({"kg": 1, "s": -1}, {}),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, {}),
    "N/V": ({"m": -1, "s": 1, "A": 1}, {}),
    "V.s/m": ({"kg": 1, "m": 1, "s": -2, "A": -1}, {}),
}

_TYPES = {"Float64": ("double", "Real", "Float64"),
          "Int32": ("int", "Integer", "Int32"),
          "Boolean": ("bool", "Boolean", "Boolean")}
_CAUSALITIES = ("parameter", "input", "output", "local")


@dataclass
class Variable:
    """One scalar FMI variable (an element of an array field has ``index`` >= 0)."""

    field: str
    name: str
    vr: int
    type: str
    causality: str
    variability: str
    start: float | int | bool | None
    unit: str | None = None
    display_unit: str | None = None
    min: float | None = None
    max: float | None = None
    description: str = ""
    index: int = -1
    size: int = 0

    @property
    def c_lvalue(self) -> str:
        return self.field if self.index < 0 else f"{self.field}[{self.index}]"

    @property
    def initial(self) -> str | None:
        if self.causality in ("parameter", "input"):
            return None  # exact (the default) for both FMI versions
        return "calculated" if self.causality == "output" else "exact"

    @property
    def has_start(self) -> bool:
        return self.causality in ("parameter", "input", "local")


@dataclass
class Component:
    """A component as described by its variables.toml."""

    name: str
    description: str
    folder: Path
    variables: list[Variable] = field(default_factory=list)
    source_text: str = ""

    def by_name(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)


def _fail(path: Path, where: str, message: str):
    raise ValueError(f"{path}: {where}: {message}")


def load_component(folder: str | Path) -> Component:
    """Read and check ``folder/variables.toml``.

    Raises
    ------
    ValueError
        Naming the file and the variable for every inconsistency: an unknown type,
        causality or unit, a duplicate name or value reference, a start value of the
        wrong size, a start outside [min, max].
    """
    folder = Path(folder)
    path = folder / "variables.toml"
    text = path.read_text()
    data = tomllib.loads(text)
    model = data.get("model") or _fail(path, "[model]", "missing table")
    comp = Component(name=model["name"], description=model.get("description", ""),
                     folder=folder, source_text=text)
    entries = []
    for inc in model.get("include", []):
        inc_path = (folder / inc).resolve()
        inc_text = inc_path.read_text()
        comp.source_text += inc_text
        entries += [(inc_path, e) for e in tomllib.loads(inc_text).get("variable", [])]
    entries += [(path, e) for e in data.get("variable", [])]
    names, vrs = set(), {0: "time"}
    for k, (path, entry) in enumerate(entries):
        where = f"variable #{k + 1} ({entry.get('name', '?')})"
        if "start_deg" in entry:
            if entry.get("unit") != "rad":
                _fail(path, where, "start_deg needs unit = 'rad'")
            deg = entry["start_deg"]
            entry = dict(entry, start=[math.radians(d) for d in deg] if isinstance(deg, list)
                         else math.radians(deg))
        for key in ("field", "name", "vr", "type", "causality"):
            if key not in entry:
                _fail(path, where, f"missing key {key!r}")
        vtype, causality = entry["type"], entry["causality"]
        if vtype not in _TYPES:
            _fail(path, where, f"type {vtype!r} is not one of {sorted(_TYPES)}")
        if causality not in _CAUSALITIES:
            _fail(path, where, f"causality {causality!r} is not one of {_CAUSALITIES}")
        unit = entry.get("unit")
        if unit is not None and unit not in UNITS:
            _fail(path, where, f"unit {unit!r} is not one of {sorted(UNITS)}")
        if unit is not None and vtype != "Float64":
            _fail(path, where, "only Float64 variables have units")
        default_var = {"parameter": "fixed", "input": "continuous", "output": "continuous",
                       "local": "continuous"}[causality]
        if vtype != "Float64" and default_var == "continuous":
            default_var = "discrete"
        variability = entry.get("variability", default_var)
        size = int(entry.get("size", 0))
        count = max(size, 1)
        start = entry.get("start")
        if causality in ("parameter", "input", "local") and start is None:
            _fail(path, where, "parameters, inputs and locals need a start value")
        if causality == "output" and start is not None:
            _fail(path, where, "outputs are calculated and take no start value")
        if isinstance(start, list):
            if len(start) != count:
                _fail(path, where, f"start has {len(start)} values, expected {count}")
            starts = start
        else:
            starts = [start] * count
        if size and "{i}" not in entry["name"]:
            _fail(path, where, "an array name needs an {i} placeholder")
        display = entry.get("display_unit")
        if display is None and unit is not None and UNITS[unit][1]:
            display = next(iter(UNITS[unit][1]))
        if display is not None and (unit is None or display not in UNITS[unit][1]):
            _fail(path, where, f"display unit {display!r} is not defined for unit {unit!r}")
        for i in range(count):
            name = entry["name"].replace("{i}", str(i + 1))
            vr = int(entry["vr"]) + i
            if name in names:
                _fail(path, where, f"duplicate name {name!r}")
            if vr in vrs:
                _fail(path, where, f"value reference {vr} is already used by {vrs[vr]!r}")
            names.add(name)
            vrs[vr] = name
            s = starts[i]
            if s is not None:
                s = {"Float64": float, "Int32": int, "Boolean": bool}[vtype](s)
                lo, hi = entry.get("min"), entry.get("max")
                if (lo is not None and s < lo) or (hi is not None and s > hi):
                    _fail(path, where, f"start {s} is outside [{lo}, {hi}]")
            comp.variables.append(Variable(
                field=entry["field"], name=name, vr=vr, type=vtype, causality=causality,
                variability=variability, start=s, unit=unit, display_unit=display,
                min=entry.get("min"), max=entry.get("max"),
                description=entry.get("description", ""),
                index=i if size else -1, size=size))
    return comp


def instantiation_token(comp: Component, extra: bytes = b"") -> str:
    """A GUID derived from the variables and the model source, so any change makes a new one."""
    digest = hashlib.md5(comp.source_text.encode() + extra).digest()
    return "{" + str(uuid.UUID(bytes=digest)) + "}"


def _c_literal(v: Variable, value) -> str:
    if v.type == "Float64":
        return repr(float(value)) if math.isfinite(value) else "NAN"
    if v.type == "Boolean":
        return "true" if value else "false"
    return str(int(value))


def generate_header(comp: Component, token: str) -> str:
    """C header: ModelData, set_start_values() and the value-reference table."""
    fields, seen = [], set()
    for v in comp.variables:
        if v.field in seen:
            continue
        seen.add(v.field)
        ctype = _TYPES[v.type][0]
        dim = f"[{v.size}]" if v.size else ""
        fields.append(f"    {ctype} {v.field}{dim};  /* {v.description} [{v.unit or '1'}] */")
    starts = [f"    d->{v.c_lvalue} = {_c_literal(v, v.start if v.start is not None else 0)};"
              for v in comp.variables]
    cause = {"parameter": "CAUSALITY_PARAMETER", "input": "CAUSALITY_INPUT",
             "output": "CAUSALITY_OUTPUT", "local": "CAUSALITY_LOCAL"}
    table = [f'    {{{v.vr}, TYPE_{v.type.upper()}, {cause[v.causality]}, '
             f'{"true" if v.variability == "tunable" else "false"}, '
             f'offsetof(ModelData, {v.c_lvalue}), "{v.name}"}},'
             for v in sorted(comp.variables, key=lambda v: v.vr)]
    return "\n".join([
        f"/* Generated from components/{comp.name}/variables.toml by stewartsim.codegen: do not edit. */",
        f"#ifndef MODEL_VARIABLES_H", "#define MODEL_VARIABLES_H",
        "#include <stdbool.h>", "#include <stddef.h>", "#include <math.h>", "",
        f'#define MODEL_IDENTIFIER "{comp.name}"',
        f'#define INSTANTIATION_TOKEN "{token}"',
        f"#define N_VARIABLES {len(comp.variables)}", "",
        "typedef struct {", *fields, "} ModelData;", "",
        "#ifdef FMI_COMMON_TABLES",
        "static void set_start_values(ModelData *d) {", *starts, "}", "",
        "static const VariableInfo VARIABLES[N_VARIABLES] = {", *table, "};",
        "#endif", "", "#endif", ""])


def _unit_definitions(units: set[str]) -> str:
    out = ["  <UnitDefinitions>"]
    for u in sorted(units):
        base, displays = UNITS[u]
        attrs = " ".join(f'{k}="{e}"' for k, e in base.items())
        out.append(f'    <Unit name="{u}">')
        out.append(f"      <BaseUnit {attrs}/>")
        for d, factor in displays.items():
            out.append(f'      <DisplayUnit name="{d}" factor="{factor!r}"/>')
        out.append("    </Unit>")
    out.append("  </UnitDefinitions>")
    return "\n".join(out)


_LOG_CATEGORIES = [("logEvents", "Events and warnings of the model"),
                   ("logStatusWarning", "Calls that return a warning"),
                   ("logStatusDiscard", "Calls that return a discard"),
                   ("logStatusError", "Calls that return an error"),
                   ("logCalls", "Every FMI call")]


def _fmt(value, vtype: str) -> str:
    if vtype == "Boolean":
        return "true" if value else "false"
    if vtype == "Int32":
        return str(int(value))
    return repr(float(value))


def model_description_xml(comp: Component, fmi_version: int, token: str,
                          sources: list[str]) -> str:
    """The modelDescription.xml of ``comp`` for FMI 2.0 or 3.0 co-simulation."""
    if fmi_version not in (2, 3):
        raise ValueError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
    units = {v.unit for v in comp.variables if v.unit} | {"s"}
    desc = quoteattr(comp.description)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    outputs = [v for v in comp.variables if v.causality == "output"]
    if fmi_version == 2:
        lines.append(
            f'<fmiModelDescription fmiVersion="2.0" modelName="{comp.name}" guid="{token}" '
            f'description={desc} generationTool="stewartsim" '
            f'variableNamingConvention="structured" numberOfEventIndicators="0">')
        lines.append(f'  <CoSimulation modelIdentifier="{comp.name}" '
                     'canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="false" '
                     'canSerializeFMUstate="false" providesDirectionalDerivative="false">')
        lines.append("    <SourceFiles>")
        lines += [f'      <File name="{s}"/>' for s in sources if s.endswith(".c")]
        lines.append("    </SourceFiles>")
        lines.append("  </CoSimulation>")
        lines.append(_unit_definitions(units))
        lines.append("  <LogCategories>")
        lines += [f'    <Category name="{n}" description="{d}"/>' for n, d in _LOG_CATEGORIES]
        lines.append("  </LogCategories>")
        lines.append(f'  <DefaultExperiment startTime="0" stepSize="0.001"/>')
        lines.append("  <ModelVariables>")
        # no explicit time variable in FMI 2: it is optional there, and the FMI Library
        # (inside libcosim) rejects an independent variable without a start value
        index = {}
        for k, v in enumerate(sorted(comp.variables, key=lambda v: v.vr)):
            index[v.vr] = k + 1
            attrs = [f'name="{v.name}"', f'valueReference="{v.vr}"', f'causality="{v.causality}"',
                     f'variability="{v.variability}"']
            if v.initial:
                attrs.append(f'initial="{v.initial}"')
            if v.description:
                attrs.append(f"description={quoteattr(v.description)}")
            tattrs = []
            if v.has_start:
                tattrs.append(f'start="{_fmt(v.start, v.type)}"')
            if v.unit:
                tattrs.append(f'unit="{v.unit}"')
                if v.display_unit:
                    tattrs.append(f'displayUnit="{v.display_unit}"')
            for key in ("min", "max"):
                if getattr(v, key) is not None and v.type != "Boolean":
                    tattrs.append(f'{key}="{_fmt(getattr(v, key), v.type)}"')
            lines.append(f'    <ScalarVariable {" ".join(attrs)}><{_TYPES[v.type][1]} '
                         f'{" ".join(tattrs)}/></ScalarVariable>')
        lines.append("  </ModelVariables>")
        lines.append("  <ModelStructure>")
        lines.append("    <Outputs>")
        lines += [f'      <Unknown index="{index[v.vr]}"/>' for v in outputs]
        lines.append("    </Outputs>")
        lines.append("    <InitialUnknowns>")
        lines += [f'      <Unknown index="{index[v.vr]}"/>' for v in outputs]
        lines.append("    </InitialUnknowns>")
        lines.append("  </ModelStructure>")
        lines.append("</fmiModelDescription>")
        return "\n".join(lines) + "\n"

    lines.append(
        f'<fmiModelDescription fmiVersion="3.0" modelName="{comp.name}" '
        f'instantiationToken="{token}" description={desc} generationTool="stewartsim" '
        f'variableNamingConvention="structured">')
    lines.append(f'  <CoSimulation modelIdentifier="{comp.name}" '
                 'canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="false" '
                 'canSerializeFMUState="false" providesDirectionalDerivatives="false" '
                 'hasEventMode="false"/>')
    lines.append(_unit_definitions(units))
    lines.append("  <LogCategories>")
    lines += [f'    <Category name="{n}" description="{d}"/>' for n, d in _LOG_CATEGORIES]
    lines.append("  </LogCategories>")
    lines.append('  <DefaultExperiment startTime="0" stepSize="0.001"/>')
    lines.append("  <ModelVariables>")
    lines.append('    <Float64 name="time" valueReference="0" causality="independent" '
                 'variability="continuous" unit="s" description="Simulation time"/>')
    for v in sorted(comp.variables, key=lambda v: v.vr):
        attrs = [f'name="{v.name}"', f'valueReference="{v.vr}"', f'causality="{v.causality}"',
                 f'variability="{v.variability}"']
        if v.initial:
            attrs.append(f'initial="{v.initial}"')
        if v.description:
            attrs.append(f"description={quoteattr(v.description)}")
        if v.has_start:
            attrs.append(f'start="{_fmt(v.start, v.type)}"')
        if v.unit:
            attrs.append(f'unit="{v.unit}"')
            if v.display_unit:
                attrs.append(f'displayUnit="{v.display_unit}"')
        for key in ("min", "max"):
            if getattr(v, key) is not None and v.type != "Boolean":
                attrs.append(f'{key}="{_fmt(getattr(v, key), v.type)}"')
        lines.append(f'    <{_TYPES[v.type][2]} {" ".join(attrs)}/>')
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    lines += [f'    <Output valueReference="{v.vr}"/>' for v in outputs]
    lines += [f'    <InitialUnknown valueReference="{v.vr}"/>' for v in outputs]
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


def build_description_xml(comp: Component, sources: list[str]) -> str:
    """sources/buildDescription.xml, read by ``fmpy compile`` (FMI 3 format, used for both)."""
    files = "\n".join(f'      <SourceFile name="{s}"/>' for s in sources if s.endswith(".c"))
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{comp.name}">\n'
            f'    <SourceFileSet language="C99">\n{files}\n'
            f''
            f'    </SourceFileSet>\n'
            f'  </BuildConfiguration>\n'
            f'</fmiBuildDescription>\n')

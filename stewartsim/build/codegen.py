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
    include = ["../common/kinematics/geometry.toml"]  # optional: variables shared by several models
    sources = ["../common/kinematics/platform.c"]     # optional: C files linked besides model.c

    [sizes]                             # optional: named array sizes (also in an included file)
    N_LEGS = 6                          # emitted as #define N_LEGS 6 in model_variables.h
    SLOTS = 100

    [[variable]]
    field = "leg_length"                # C field in ModelData
    name = "leg[{i}].length"            # FMI name; {i} is 1-based for arrays
    size = "N_LEGS"                     # optional: an array of scalars (an integer or a size expression)
    vr = 100                            # first value reference (vr + i - 1)
    type = "Float64"                    # Float64 | Int32 | Boolean
    causality = "output"                # parameter | input | output | local
    variability = "continuous"          # optional: default by causality/type
    unit = "m"                          # optional, Float64 only (see UNITS)
    start = 1.0                         # scalar or list (size entries)
    start_deg = 20.0                    # instead of start, for unit = "rad"
    min = 0.0                           # optional (an Int32 bound may be a size expression)
    max = 2.0                           # optional
    description = "..."                 # {SLOTS}, {SLOTS - 1}: the value of a size expression

    [[variant]]                         # optional, any number: another FMU of the same model.c
    name = "RotaryMotionController"     # its model identifier (unique among all components)
    description = "..."                 # optional: default the model's description
    units = { "m" = "rad", "m/s" = "rad/s", "N" = "N.m" }  # unit substitution (both sides in UNITS)

A variant is the model with other units: the same variables, value references, start
values, bounds and descriptions, each unit looked up once in ``units`` (a unit not in it
stays; the substitution does not chain, so {"m" = "rad"} leaves "rad/s" as it is). A
variable whose unit is substituted takes the new unit's first display unit (see UNITS), or
none. ``load_component(folder, variant="RotaryMotionController")`` loads it; the numbers
are the C code's, so the substitution must describe what the values mean when the model
is used that way (a leg controller driving rail angles in rad). The build compiles the
folder's model.c into one more FMU per variant (:mod:`stewartsim.build.fmubuild`).

An *effect mark* on a ``[[variable]]`` says that the parameter is an effect a real machine may
have and the nominal model lacks (its start value leaves it off), for ``stewartsim diagnose``
(:mod:`stewartsim.diagnosis.marks`). It is one line (the instantiation token ignores lines
that begin with ``effect =``), a table or a list of tables::

    effect = { name = "backlash", step = 2e-5, bounds = [0.0, 0.002] }
    effect = [{ name = "coulomb", step = 10.0, bounds = [0.0, 2000.0] }, { name = "coulomb_asymmetry", coefficient = 0.5, ... }]

``name`` (the effect; parameters of one model with the same name move together, each by
``coefficient`` times the magnitude), ``step`` (the sensitivity perturbation) and ``bounds``
(of the magnitude) are required, SI. Optional: ``coefficient`` (default 1; "reciprocal": the
parameter is 1 / magnitude, 0 at 0, e.g. a quantum given as pulses per metre), ``unit`` (of
the magnitude, default the variable's), ``resolution``, ``tier``, ``requires``, ``evidence``
("velocity_sign" or "lag": what tells it from a look-alike; "staircase": a quantum that rounds
the output ``signal`` names, searched by the residual's match to the staircase it leaves),
``signal`` (with "staircase": an output of the model, ``{i}`` for each element of an array,
e.g. ``"command[{i}].position"``; the side file lists the elements as ``signals``), ``shared`` (an array: also one
candidate moving every element together, default true) and ``models`` (a mark in a shared
include applies to these models only). :func:`effect_marks` lists them (the build packs them
as ``extra/org.stewartsim/effects.json`` into the FMU); they change neither the model
descriptions nor the instantiation token.

A size expression is an integer, a name of ``[sizes]``, or names and integers joined by
``+``, ``-``, ``*`` and parentheses (``"N_LEGS * SLOTS"``). The header defines every size as a
macro and dimensions the array with the expression, so model.c loops over ``SLOTS`` and the
buffer of ``N_LEGS * SLOTS`` elements without a constant of its own: the size is written once,
here. Size names are upper case C identifiers; a name defined in two tables must have one value.

``sources`` (paths relative to the component folder, like ``include``) are the C files the
component links besides its model.c and the FMI layer of components/common/fmi, and header-only
files whose folder the model includes from; :mod:`stewartsim.build.fmubuild` compiles only these
and packs them, with every header they include, into the FMU's sources/.

Value reference 0 is reserved for ``time`` (the independent variable of the FMI 3.0
model description; FMI 2.0 leaves it implicit).
"""

from __future__ import annotations

import ast
import hashlib
import math
import operator
import re
import tomllib
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

from stewartsim.build.marks import check_marks, fail as _fail, resolve_signals

__all__ = ["UNITS", "Variable", "Variant", "Component", "load_component", "variants",
           "size_value", "generate_header", "model_description_xml", "build_description_xml",
           "instantiation_token", "effect_marks"]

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
    # rotary counterparts (the variants of a linear axis used on an angle)
    "1/rad": ({"rad": -1}, {"1/deg": math.pi / 180.0}),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, {}),
    "kg.m2": ({"kg": 1, "m": 2}, {}),
    "N.m.s/rad": ({"kg": 1, "m": 2, "s": -1, "rad": -1}, {"N.m.s/deg": math.pi / 180.0}),
    "N.m/V": ({"s": 1, "A": 1}, {}),
    "V.s/rad": ({"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1}, {"V.s/deg": math.pi / 180.0}),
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
    size_expr: str = ""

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
class Variant:
    """A ``[[variant]]`` table: another FMU of the same model, with other units."""

    name: str
    description: str
    units: dict[str, str]


@dataclass
class Component:
    """A component as described by its variables.toml.

    ``base`` is the model name of the folder's ``[model]`` when this is one of its
    variants (then ``name`` is the variant's), else None; ``variants`` are the folder's
    ``[[variant]]`` tables either way. ``sizes`` are the named sizes of ``[sizes]`` (its
    own and its includes'), in the order defined; ``sources`` the resolved paths of
    ``[model] sources``.
    """

    name: str
    description: str
    folder: Path
    variables: list[Variable] = field(default_factory=list)
    source_text: str = ""
    base: str | None = None
    variants: list[Variant] = field(default_factory=list)
    sizes: dict[str, int] = field(default_factory=dict)
    sources: list[Path] = field(default_factory=list)
    marks: list[dict] = field(default_factory=list)

    def by_name(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)



_VARIANT_KEYS = {"name", "description", "units"}
#: a line that holds an effect mark (left out of the instantiation token)
_MARK_LINE = re.compile(r"^\s*effect\s*=.*$\n?", re.M)
_SIZE_NAME = re.compile(r"[A-Z][A-Z0-9_]*\Z")
_RESERVED = {"MODEL_IDENTIFIER", "INSTANTIATION_TOKEN", "N_VARIABLES", "MODEL_VARIABLES_H"}
_SIZE_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul}
#: a placeholder in a description: {NAME} or {NAME - 1}, upper case (names' {i} is not one)
_PLACEHOLDER = re.compile(r"\{([A-Z][A-Z0-9_ +*()-]*)\}")


def size_value(expr, sizes: dict[str, int]) -> int:
    """The value of a size expression: an integer, or names of ``sizes`` and integers
    joined by ``+``, ``-``, ``*`` and parentheses.

    >>> size_value("N_LEGS * SLOTS", {"N_LEGS": 6, "SLOTS": 100})
    600
    >>> size_value(6, {})
    6

    Raises
    ------
    ValueError
        For a name that is not in ``sizes``, or anything but the above.
    """
    if isinstance(expr, int) and not isinstance(expr, bool):
        return expr
    if not isinstance(expr, str):
        raise ValueError(f"{expr!r} is neither an integer nor a size expression")
    try:
        tree = ast.parse(expr, mode="eval").body
    except SyntaxError:
        raise ValueError(f"{expr!r} is not a size expression") from None

    def value(node) -> int:
        if isinstance(node, ast.Constant) and type(node.value) is int:
            return node.value
        if isinstance(node, ast.Name):
            if node.id not in sizes:
                raise ValueError(f"{expr!r}: {node.id!r} is not a size of [sizes] {sorted(sizes)}")
            return sizes[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in _SIZE_OPS:
            return _SIZE_OPS[type(node.op)](value(node.left), value(node.right))
        raise ValueError(f"{expr!r}: a size expression has names of [sizes], integers, "
                         "+, - and * only")
    return value(tree)


def _variants(path: Path, data: dict) -> list[Variant]:
    """The checked ``[[variant]]`` tables of one parsed variables.toml."""
    model_name = data["model"]["name"]
    out, seen = [], {model_name}
    for k, entry in enumerate(data.get("variant", [])):
        where = f"[[variant]] #{k + 1} ({entry.get('name', '?')})"
        for key in ("name", "units"):
            if key not in entry:
                _fail(path, where, f"missing key {key!r}")
        extra = sorted(set(entry) - _VARIANT_KEYS)
        if extra:
            _fail(path, where, f"unknown key(s) {extra}; a variant has {sorted(_VARIANT_KEYS)}")
        name = entry["name"]
        if not (isinstance(name, str) and name.isidentifier()):
            _fail(path, where, f"name {name!r} is not a C identifier (it is the model identifier)")
        if name in seen:
            _fail(path, where, f"name {name!r} is already used by the model or another variant")
        seen.add(name)
        units = entry["units"]
        if not isinstance(units, dict) or not units:
            _fail(path, where, "units must be a table of unit substitutions, base unit = variant unit")
        for old, new in units.items():
            for u in (old, new):
                if u not in UNITS:
                    _fail(path, where, f"variant {name!r}: unit {u!r} in its substitution "
                                       f"{{{old!r} = {new!r}}} is not one of {sorted(UNITS)}")
        out.append(Variant(name=name, description=entry.get("description", data["model"].get(
            "description", "")), units=dict(units)))
    return out


def variants(folder: str | Path) -> list[Variant]:
    """The ``[[variant]]`` tables of ``folder/variables.toml``, checked, without loading the variables."""
    path = Path(folder) / "variables.toml"
    data = tomllib.loads(path.read_text())
    if "model" not in data:
        _fail(path, "[model]", "missing table")
    return _variants(path, data)


def _sizes(tables: list[tuple[Path, dict]]) -> dict[str, int]:
    """The ``[sizes]`` of the parsed files, checked: upper case names, positive integers,
    one value per name."""
    sizes: dict[str, int] = {}
    for path, data in tables:
        table = data.get("sizes", {})
        if not isinstance(table, dict):
            _fail(path, "[sizes]", "must be a table of NAME = integer")
        for name, value in table.items():
            where = f"[sizes] {name}"
            if not _SIZE_NAME.match(name) or name in _RESERVED:
                _fail(path, where, "a size name is an upper case C identifier other than "
                                   f"{sorted(_RESERVED)}")
            if type(value) is not int or value < 1:
                _fail(path, where, f"{value!r} is not a positive integer")
            if sizes.get(name, value) != value:
                _fail(path, where, f"{value} differs from the {sizes[name]} of an included file")
            sizes[name] = value
    return sizes


def _declared_sources(path: Path, folder: Path, model: dict) -> list[Path]:
    """The files of ``[model] sources``, resolved and checked to exist."""
    sources = model.get("sources", [])
    if not isinstance(sources, list) or not all(isinstance(s, str) for s in sources):
        _fail(path, "[model] sources", "must be a list of paths relative to the component folder")
    out: list[Path] = []
    for s in sources:
        p = (folder / s).resolve()
        if p.suffix not in (".c", ".h"):
            _fail(path, "[model] sources", f"{s!r} is neither a .c nor a .h file")
        if not p.is_file():
            _fail(path, "[model] sources", f"{s!r} does not exist ({p})")
        if p in out or p == (folder / "model.c").resolve():
            _fail(path, "[model] sources", f"{s!r} is listed twice (model.c is always linked)")
        out.append(p)
    return out


def _describe(path: Path, where: str, text: str, sizes: dict[str, int]) -> str:
    """``text`` with each ``{SIZE EXPRESSION}`` replaced by its value."""
    def replace(match: re.Match) -> str:
        try:
            return str(size_value(match.group(1), sizes))
        except ValueError as exc:
            _fail(path, where, f"description: {exc}")
    return _PLACEHOLDER.sub(replace, text)


def _check_entry(path: Path, where: str, entry: dict, sizes: dict[str, int]) -> dict:
    """The entry with its keys, type, causality, unit and start checked, ``start_deg``
    turned into ``start``, and ``size``, ``min``, ``max`` and the description evaluated."""
    if "start_deg" in entry:
        if entry.get("unit") != "rad":
            _fail(path, where, "start_deg needs unit = 'rad'")
        deg = entry["start_deg"]
        entry = dict(entry, start=[math.radians(d) for d in deg] if isinstance(deg, list)
                     else math.radians(deg))
    for key in ("field", "name", "vr", "type", "causality"):
        if key not in entry:
            _fail(path, where, f"missing key {key!r}")
    vtype, causality, unit = entry["type"], entry["causality"], entry.get("unit")
    if vtype not in _TYPES:
        _fail(path, where, f"type {vtype!r} is not one of {sorted(_TYPES)}")
    if causality not in _CAUSALITIES:
        _fail(path, where, f"causality {causality!r} is not one of {_CAUSALITIES}")
    if unit is not None and unit not in UNITS:
        _fail(path, where, f"unit {unit!r} is not one of {sorted(UNITS)}")
    if unit is not None and vtype != "Float64":
        _fail(path, where, "only Float64 variables have units")
    if causality in ("parameter", "input", "local") and entry.get("start") is None:
        _fail(path, where, "parameters, inputs and locals need a start value")
    if causality == "output" and entry.get("start") is not None:
        _fail(path, where, "outputs are calculated and take no start value")
    entry = dict(entry, description=_describe(path, where, entry.get("description", ""), sizes))
    for key in ("size", "min", "max"):
        if isinstance(entry.get(key), str):
            try:
                entry[key] = size_value(entry[key], sizes)
            except ValueError as exc:
                _fail(path, where, f"{key}: {exc}")
    return entry


def _expand(path: Path, where: str, raw: dict, comp: Component, substitution: dict[str, str],
            names: set, vrs: dict) -> list[Variable]:
    """The scalar variables of one ``[[variable]]`` entry (``size`` of them for an array)."""
    entry = _check_entry(path, where, raw, comp.sizes)
    vtype, causality, unit = entry["type"], entry["causality"], entry.get("unit")
    default_var = "continuous" if causality != "parameter" else "fixed"
    if vtype != "Float64" and default_var == "continuous":
        default_var = "discrete"
    variability = entry.get("variability", default_var)
    size = int(entry.get("size", 0))
    size_expr = raw["size"] if isinstance(raw.get("size"), str) else ""
    count = max(size, 1)
    start = entry.get("start")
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
    if unit in substitution:  # a variant: the new unit with its own display unit
        unit = substitution[unit]
        display = next(iter(UNITS[unit][1]), None)
    out = []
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
        out.append(Variable(
            field=entry["field"], name=name, vr=vr, type=vtype, causality=causality,
            variability=variability, start=s, unit=unit, display_unit=display,
            min=entry.get("min"), max=entry.get("max"), description=entry["description"],
            index=i if size else -1, size=size, size_expr=size_expr))
    return out


def load_component(folder: str | Path, variant: str | None = None) -> Component:
    """Read and check ``folder/variables.toml``; with ``variant``, as that ``[[variant]]``.

    Parameters
    ----------
    folder : str or Path
        The component folder.
    variant : str, optional
        Name of one of its ``[[variant]]`` tables: the component takes the variant's name
        and description and has its units substituted (see the module docstring).

    Raises
    ------
    ValueError
        Naming the file and the variable for every inconsistency: an unknown type,
        causality or unit, a duplicate name or value reference, a start value of the
        wrong size, a start outside [min, max], a size expression with an unknown name;
        naming the variant for a variant table without a name or units, with an unknown
        key, or with a unit in its substitution that is not in UNITS; an unknown
        ``variant``; a malformed ``[sizes]`` table; a ``[model] sources`` file that does
        not exist.
    """
    folder = Path(folder)
    path = folder / "variables.toml"
    text = path.read_text()
    data = tomllib.loads(text)
    model = data.get("model") or _fail(path, "[model]", "missing table")
    comp = Component(name=model["name"], description=model.get("description", ""),
                     folder=folder, source_text=text)
    comp.variants = _variants(path, data)
    substitution = {}
    if variant is not None:
        chosen = next((v for v in comp.variants if v.name == variant), None)
        if chosen is None:
            _fail(path, "[[variant]]", f"no variant {variant!r}; the file has "
                                       f"{[v.name for v in comp.variants]}")
        comp.base, comp.name, comp.description = comp.name, chosen.name, chosen.description
        substitution = chosen.units
    tables = []
    for inc in model.get("include", []):
        inc_path = (folder / inc).resolve()
        inc_text = inc_path.read_text()
        comp.source_text += inc_text
        tables.append((inc_path, tomllib.loads(inc_text)))
    tables.append((path, data))
    comp.sizes = _sizes(tables)
    comp.sources = _declared_sources(path, folder, model)
    entries = [(p, e) for p, table in tables for e in table.get("variable", [])]
    names, vrs = set(), {0: "time"}
    for k, (p, entry) in enumerate(entries):
        where = f"variable #{k + 1} ({entry.get('name', '?')})"
        comp.variables += _expand(p, where, entry, comp, substitution, names, vrs)
        if "effect" in entry:
            comp.marks += check_marks(p, where, entry, comp, substitution)
    for m in comp.marks:
        resolve_signals(m, comp)
    return comp


def effect_marks(comp: Component) -> dict:
    """The effect marks of `comp` as the FMU's side file holds them (JSON-ready).

    Returns
    -------
    dict
        ``{"format": 1, "model": name, "effects": [mark, ...]}``; each mark has ``name``,
        ``parameter`` (the FMI name, ``{i}`` for an array's element), ``size`` (0 for a
        scalar), ``unit``, ``coefficient``, ``step``, ``bounds``, ``resolution``, ``tier``,
        ``requires``, ``evidence``, ``shared`` and ``description`` (and ``signals`` for a
        staircase), SI.
    """
    return {"format": 1, "model": comp.name, "effects": [dict(m) for m in comp.marks]}


def instantiation_token(comp: Component, extra: bytes = b"") -> str:
    """A GUID derived from the variables and the model source, so any change makes a new one.

    A variant's includes its name, so it differs from its base's and from every other variant's.
    """
    variant = f"\n[variant {comp.name}]\n".encode() if comp.base else b""
    text = _MARK_LINE.sub("", comp.source_text)  # an effect mark is for the diagnosis only
    digest = hashlib.md5(text.encode() + variant + extra).digest()
    return "{" + str(uuid.UUID(bytes=digest)) + "}"


def _c_literal(v: Variable, value) -> str:
    if v.type == "Float64":
        return repr(float(value)) if math.isfinite(value) else "NAN"
    if v.type == "Boolean":
        return "true" if value else "false"
    return str(int(value))


def _stored_after(a: Variable, b: Variable, after: dict[str, str]) -> bool:
    """Whether Float64 ``b`` is stored right after Float64 ``a``: the next element of its array,
    or the first of the field declared next (the header asserts the offsets)."""
    if a.type != "Float64" or b.type != "Float64":
        return False
    if a.field == b.field:
        return b.index == a.index + 1
    return after.get(a.field) == b.field and a.index == a.size - 1 and b.index <= 0


def _block_tables(comp: Component, order: list[str]) -> dict[str, list[str]]:
    """The shared layer's get/set tables in C (``order``: the fields as declared): ``table``, the
    VARIABLES rows by vr with their ``run`` (how many rows from this one on are one Float64 block:
    consecutive references, one causality and tunability, stored one after the other; 0 for
    other types); ``index``, vr -> 1 + row (empty from vr 65536 on: a binary search); ``terms``,
    the Float64 outputs' finiteness check per block stored one after the other; ``asserts``, the
    offsets of a block that spans two fields."""
    after = dict(zip(order, order[1:]))
    cause = {c: f"CAUSALITY_{c.upper()}" for c in _CAUSALITIES}
    by_vr = sorted(comp.variables, key=lambda v: v.vr)
    runs, junctions = [0] * (len(by_vr) + 1), set()
    for k in range(len(by_vr) - 1, -1, -1):
        v, w = by_vr[k], by_vr[k + 1] if k + 1 < len(by_vr) else None
        joined = (w is not None and w.vr == v.vr + 1 and w.causality == v.causality and _stored_after(v, w, after)
                  and (w.variability == "tunable") == (v.variability == "tunable"))
        runs[k] = 0 if v.type != "Float64" else runs[k + 1] + 1 if joined else 1
        if joined and v.field != w.field:
            junctions.add((v.field, w.field))
    table = [f'    {{{v.vr}, TYPE_{v.type.upper()}, {cause[v.causality]}, '
             f'{"true" if v.variability == "tunable" else "false"}, '
             f'offsetof(ModelData, {v.c_lvalue}), "{v.name}", {run}}},' for v, run in zip(by_vr, runs)]
    rows = {v.vr: k + 1 for k, v in enumerate(by_vr)}
    index = [rows.get(r, 0) for r in range(by_vr[-1].vr + 1)] if by_vr and by_vr[-1].vr < 65536 else []
    stored = sorted((v for v in comp.variables if v.type == "Float64" and v.causality == "output"),
                    key=lambda v: (order.index(v.field), v.index))
    blocks: list[list[Variable]] = []
    for v in stored:
        joined = blocks and _stored_after(blocks[-1][-1], v, after)
        junctions |= {(blocks[-1][-1].field, v.field)} if joined and blocks[-1][-1].field != v.field else set()
        blocks[-1].append(v) if joined else blocks.append([v])
    return {"table": table, "index": index,
            "terms": [f"        | nonfinite_bits(p + offsetof(ModelData, {b[0].c_lvalue}), {len(b)})" for b in blocks],
            "asserts": [f"typedef char stored_after_{a}[offsetof(ModelData, {b}) == offsetof(ModelData, {a}) + "
                        f"sizeof(((ModelData *)0)->{a}) ? 1 : -1];" for a, b in sorted(junctions)]}


def generate_header(comp: Component, token: str) -> str:
    """C header: ModelData, set_start_values() and the tables of the shared layer's get/set."""
    fields, order = [], []
    for v in comp.variables:
        if v.field in order:
            continue
        order.append(v.field)
        ctype = _TYPES[v.type][0]
        dim = f"[{v.size_expr or v.size}]" if v.size else ""
        fields.append(f"    {ctype} {v.field}{dim};  /* {v.description} [{v.unit or '1'}] */")
    starts = [f"    d->{v.c_lvalue} = {_c_literal(v, v.start if v.start is not None else 0)};"
              for v in comp.variables]
    t = _block_tables(comp, order)
    return "\n".join([
        f"/* Generated from components/{comp.base or comp.name}/variables.toml"
        + (f" (variant {comp.name})" if comp.base else "") + " by stewartsim.build.codegen: do not edit. */",
        f"#ifndef MODEL_VARIABLES_H", "#define MODEL_VARIABLES_H",
        "#include <stdbool.h>", "#include <stddef.h>", "#include <math.h>", "",
        f'#define MODEL_IDENTIFIER "{comp.name}"',
        f'#define INSTANTIATION_TOKEN "{token}"',
        f"#define N_VARIABLES {len(comp.variables)}", "",
        *(["/* [sizes] of variables.toml */", *(f"#define {k} {n}" for k, n in comp.sizes.items()), ""]
          if comp.sizes else []),
        "typedef struct {", *fields, "} ModelData;", "",
        "#ifdef FMI_COMMON_TABLES",
        "static void set_start_values(ModelData *d) {", *starts, "}", "",
        "/* by value reference: vr, type, causality, tunable, offset, name, run (how many rows from",
        " * this one on are one Float64 block: consecutive references stored one after the other) */",
        "static const VariableInfo VARIABLES[N_VARIABLES] = {", *t["table"], "};", "",
        "/* value reference -> 1 + its row of VARIABLES, 0 for none (size 0: a binary search) */",
        f"#define VR_INDEX_SIZE {len(t['index'])}",
        *(["static const unsigned short VR_INDEX[VR_INDEX_SIZE] = {", *("    " + ", ".join(map(str, t["index"][k:k + 24])) + ","
                                                                      for k in range(0, len(t["index"]), 24)), "};"]
          if t["index"] else []), "",
        "/* nonzero when a Float64 output is not finite (its blocks stored one after the other) */",
        "static inline uint64_t outputs_nonfinite(const ModelData *d) {",
        "    const char *p = (const char *)d;", "    (void)p;", "    return 0", *t["terms"], "        ;", "}",
        *(["", "/* blocks that span two fields: the second field stored right after the first */", *t["asserts"]]
          if t["asserts"] else []),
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
            f'    </SourceFileSet>\n'
            f'  </BuildConfiguration>\n'
            f'</fmiBuildDescription>\n')

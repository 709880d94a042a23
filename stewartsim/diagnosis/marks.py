"""The candidates a system's FMUs can express: the effect marks of their variables, as effects.

Every effect parameter of a component carries an *effect mark* in its variables.toml (schema:
:mod:`stewartsim.build.codegen`), and the build packs the marks into the FMU as
``extra/org.stewartsim/effects.json``, so a diagnosis needs only the ``.fmu``. For an FMU
built before the marks existed, the component's variables.toml in the checkout is read
instead (:func:`component_marks`).

:func:`marked_effects` turns the marks of every instance of a system into candidate
:class:`~stewartsim.diagnosis.effects.Effect` s:

* the parameters of one instance with the same mark name move together (Coulomb's positive
  and negative levels);
* a scalar parameter gives one candidate, named after the mark (``screw_lead``);
* an array parameter (one element per leg or axis) gives one candidate per element
  (``backlash_3``: leg 3 alone) and, unless the mark says ``shared = false``, one moving
  every element by the same magnitude (``backlash``);
* when two instances carry a mark of the same name, the candidates are prefixed by the
  instance (``servo_delay``, ``controller_delay``);
* title, signature and display unit come from the template of the same name in
  ``templates.toml`` when there is one (and its unit agrees), else from the variable.

A system's ``effects.toml`` takes them with ``[candidates] marked = true`` (and narrows them
with ``instances``, ``legs`` and ``exclude``); a system without an ``effects.toml`` gets all
of them (:func:`stewartsim.diagnosis.effects.library_for_system`).

SI units, as the marks declare them.
"""

from __future__ import annotations

import fnmatch
import json
import tomllib
import zipfile
from pathlib import Path
from typing import Iterable, Sequence

from stewartsim.diagnosis.effects import RECIPROCAL, Component, Effect, check_effect, load_templates
from stewartsim.errors import InputError
from stewartsim.paths import ROOT

__all__ = ["MARKS_FILE", "fmu_marks", "component_marks", "marked_effects"]

#: the side file of an FMU that holds its effect marks (written by stewartsim.build.fmubuild)
MARKS_FILE = "extra/org.stewartsim/effects.json"


def fmu_marks(fmu: str | Path) -> list[dict] | None:
    """The effect marks packed into `fmu`, or None when it holds no side file."""
    try:
        with zipfile.ZipFile(fmu) as z:
            if MARKS_FILE not in z.namelist():
                return None
            doc = json.loads(z.read(MARKS_FILE))
    except (OSError, zipfile.BadZipFile, ValueError) as exc:
        raise InputError(f"{fmu}: cannot read its effect marks ({MARKS_FILE}): {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != 1 or not isinstance(doc.get("effects"), list):
        raise InputError(f"{fmu}: {MARKS_FILE} is not an effect-mark file of format 1")
    return list(doc["effects"])


def component_marks(fmu: str | Path) -> tuple[list[dict], str]:
    """The effect marks of the model in `fmu`, and where they were read.

    From the FMU's side file; for an FMU without one, from the variables.toml of the
    component of the same model name in the checkout's components/ (none: no marks).
    """
    marks = fmu_marks(fmu)
    if marks is not None:
        return marks, f"{Path(fmu).name}:{MARKS_FILE}"
    from stewartsim.fmi.model_description import model_description

    name = model_description(fmu).model_identifier
    for path in sorted((ROOT / "components").glob("*/variables.toml")):
        doc = tomllib.loads(path.read_text())
        base = doc.get("model", {}).get("name")
        variant = next((v for v in doc.get("variant", []) if v.get("name") == name), None)
        if name == base or variant is not None:
            units = variant.get("units", {}) if variant else {}
            return _source_marks(path, doc, base, units), f"components/{path.parent.name}/variables.toml"
    return [], ""


def _source_marks(path: Path, doc: dict, model: str, units: dict) -> list[dict]:
    """The marks of a variables.toml as :func:`stewartsim.build.codegen.effect_marks` lists them (the
    build checks them; this reads a checked file, for an FMU built before the side file existed)."""
    tables = [tomllib.loads((path.parent / inc).read_text()) for inc in doc.get("model", {}).get("include", [])]
    tables.append(doc)
    sizes = {k: v for t in tables for k, v in t.get("sizes", {}).items()}
    outputs = [(e["name"], int(sizes.get(e.get("size", 0), e.get("size", 0))))
               for t in tables for e in t.get("variable", []) if e.get("causality") == "output"]
    out = []
    for t in tables:
        for entry in t.get("variable", []):
            raw = entry.get("effect")
            for m in ([] if raw is None else raw if isinstance(raw, list) else [raw]):
                if "models" in m and model not in m["models"]:
                    continue
                size = entry.get("size", 0)
                unit = m.get("unit", entry.get("unit") or "1")
                out.append({"name": m["name"], "parameter": entry["name"], "size": int(sizes.get(size, size)),
                            "unit": units.get(unit, unit), "coefficient": m.get("coefficient", 1.0),
                            "step": float(m["step"]), "bounds": [float(x) for x in m["bounds"]],
                            "resolution": float(m.get("resolution", 0.0)), "tier": int(m.get("tier", 1)),
                            "requires": list(m.get("requires", [])), "evidence": m.get("evidence", ""),
                            "shared": bool(m.get("shared", True)), "description": entry.get("description", "")})
                if "signal" in m:  # a staircase: the outputs it rounds, every element of an array
                    out[-1]["signals"] = [name.replace("{i}", str(i)) if size else name for name, size in outputs
                                          if name == m["signal"] for i in (range(1, size + 1) if size else [0])]
    return out


def _words(name: str, unit: str, param: str, description: str, templates: dict) -> dict:
    t = templates.get(name, {})
    if t and str(t.get("unit", "1")) == unit:
        return {k: t[k] for k in ("title", "signature", "description", "display_unit", "display_scale") if k in t}
    return {"title": f"{name.replace('_', ' ')} ({param})", "description": description,
            "display_unit": unit}


def _instance_effects(instance: str, marks: Sequence[dict], count: dict[str, int], legs: set | None,
                      templates: dict) -> list[Effect]:
    def prefixed(name: str) -> str:
        return f"{instance}_{name}" if count.get(name, 0) > 1 else name

    groups: dict[str, list[dict]] = {}
    for m in marks:
        groups.setdefault(m["name"], []).append(m)
    out = []
    for name, ms in groups.items():
        first = ms[0]
        base = prefixed(name)
        size = max(int(m["size"]) for m in ms)
        words = _words(name, first["unit"], f"{instance}.{first['parameter']}", first.get("description", ""),
                       templates)
        req = [prefixed(r) for r in first.get("requires", [])]

        def effect(ename, label, elements, requires):
            coefs = {}
            for m in ms:
                coef = RECIPROCAL if m["coefficient"] == "reciprocal" else float(m["coefficient"])
                for i in (elements if m["size"] else [None]):
                    p = m["parameter"] if i is None else m["parameter"].replace("{i}", str(i))
                    coefs[f"{instance}.{p}"] = coef
            return check_effect(Effect(
                name=ename, title=words.get("title", ename) + (f", {label}" if label else ""), unit=first["unit"],
                components=(Component(label="", coefficients=coefs),), step=float(first["step"]),
                bounds=(float(first["bounds"][0]), float(first["bounds"][1])),
                resolution=float(first.get("resolution", 0.0)), requires=tuple(requires),
                tier=int(first.get("tier", 1)), signature=str(words.get("signature", "")),
                description=str(words.get("description", "")), display_unit=str(words.get("display_unit", "")),
                display_scale=float(words.get("display_scale", 1.0)), template=None,
                evidence=str(first.get("evidence", "")),
                signals=tuple(f"{instance}.{x}" for x in first.get("signals", ()))))

        if size == 0:
            out.append(effect(base, "", [], req))
            continue
        elements = [i for i in range(1, size + 1) if legs is None or i in legs]
        if not elements:
            continue
        if first.get("shared", True) and len(elements) > 1:
            out.append(effect(base, "every leg", elements, req))
        for i in elements:
            out.append(effect(f"{base}_{i}", f"leg {i}", [i], [f"{r}_{i}" for r in req]))
    return out


def marked_effects(system, *, instances: Iterable[str] | None = None, legs: Iterable[int] | None = None,
                   exclude: Iterable[str] = ()) -> list[Effect]:
    """The candidate effects the marks of `system`'s FMUs give (see the module docstring).

    Parameters
    ----------
    system : stewartsim.system.ssp.System
        Its ``components`` (instance -> component with an ``fmu`` path), in order.
    instances : iterable of str, optional
        Only the marks of these instances (unknown names raise).
    legs : iterable of int, optional
        Only these elements of array parameters (1-based).
    exclude : iterable of str
        Glob patterns of candidate names left out (``"*deadzone*"``).

    Returns
    -------
    list of Effect
        In the order of the instances and, per instance, of the marks in its variables.toml.
    """
    comps = dict(system.components)
    chosen = list(comps) if instances is None else list(instances)
    unknown = [i for i in chosen if i not in comps]
    if unknown:
        raise InputError(f"[candidates] instances: {', '.join(unknown)} not in the system (it has "
                         f"{', '.join(comps)})")
    per: dict[str, list[dict]] = {}
    for inst in chosen:
        fmu = comps[inst].fmu
        per[inst] = component_marks(fmu)[0] if Path(fmu).exists() else []
    count: dict[str, int] = {}
    for ms in per.values():
        for n in {m["name"] for m in ms}:
            count[n] = count.get(n, 0) + 1
    templates = load_templates()
    legset = None if legs is None else {int(i) for i in legs}
    out: list[Effect] = []
    for inst, ms in per.items():
        out += _instance_effects(inst, ms, count, legset, templates)
    patterns = list(exclude)
    return [e for e in out if not any(fnmatch.fnmatchcase(e.name, p) for p in patterns)]

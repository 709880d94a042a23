"""The effect marks of a variables.toml, checked (the schema is in :mod:`stewartsim.build.codegen`'s docstring).

:func:`check_marks` checks the ``effect = {...}`` marks of one ``[[variable]]`` entry and
lists them as the FMU's side file holds them; :func:`resolve_signals` turns a staircase
mark's ``signal`` pattern into the model's output names once all variables are read.
Errors name the file and the variable (``ValueError``, as the rest of the build).
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = ["MARK_KEYS", "EVIDENCE", "fail", "check_marks", "resolve_signals"]

#: the keys a mark may have, and the evidence kinds
MARK_KEYS = {"name", "step", "bounds", "coefficient", "unit", "resolution", "tier", "requires", "evidence",
             "shared", "models", "signal"}
EVIDENCE = ("", "velocity_sign", "lag", "staircase")


def fail(path: Path, where: str, message: str):
    """Raise the build's error: ``ValueError("<file>: <where>: <message>")``."""
    raise ValueError(f"{path}: {where}: {message}")


def resolve_signals(mark: dict, comp) -> None:
    """Resolve a staircase mark's ``signal`` (``{i}``: every element) to the model's output names, as ``signals``."""
    pattern = mark.pop("signal", None)
    path, where = comp.folder / "variables.toml", f"variable {mark['parameter']!r}"
    if mark["evidence"] != "staircase":
        if pattern is not None:
            fail(path, where, "effect: signal is for evidence = \"staircase\" only")
        return
    if not isinstance(pattern, str) or not pattern:
        fail(path, where, "effect: evidence = \"staircase\" needs signal = \"<output>\"")
    rx = re.compile(re.escape(pattern).replace(re.escape("{i}"), r"(\d+)") + r"\Z")
    found = sorted(((int(g.group(1)) if g.groups() else 0, v.name) for v in comp.variables
                    if (g := rx.match(v.name)) and v.causality == "output"))
    if not found:
        fail(path, where, f"effect: signal {pattern!r} names no output of {comp.name}")
    mark["signals"] = [name for _, name in found]


def check_marks(path: Path, where: str, entry: dict, comp, substitution: dict[str, str]) -> list[dict]:
    """The checked effect marks of one ``[[variable]]`` entry that apply to `comp` (see the module docstring)."""
    raw = entry["effect"]
    marks = raw if isinstance(raw, list) else [raw]
    out = []
    for m in marks:
        if not isinstance(m, dict):
            fail(path, where, f"effect must be a table or a list of tables, got {m!r}")
        extra = sorted(set(m) - MARK_KEYS)
        if extra:
            fail(path, where, f"effect: unknown key(s) {extra}; a mark has {sorted(MARK_KEYS)}")
        for key in ("name", "step", "bounds"):
            if key not in m:
                fail(path, where, f"effect: missing key {key!r}")
        if entry["causality"] != "parameter" or entry["type"] == "Boolean":
            fail(path, where, "effect: only Float64 and Int32 parameters can be effects")
        b = m["bounds"]
        if (not isinstance(b, list) or len(b) != 2 or not all(isinstance(x, (int, float)) for x in b)
                or not b[0] <= 0.0 <= b[1] or not b[0] < b[1]):
            fail(path, where, f"effect: bounds must be [lower, upper] around 0 (off), got {b!r}")
        if not (isinstance(m["step"], (int, float)) and m["step"] > 0):
            fail(path, where, f"effect: step must be > 0, got {m['step']!r}")
        coef = m.get("coefficient", 1.0)
        if coef != "reciprocal" and not (isinstance(coef, (int, float)) and coef != 0):
            fail(path, where, f"effect: coefficient must be a non-zero number or 'reciprocal', got {coef!r}")
        if m.get("evidence", "") not in EVIDENCE:
            fail(path, where, f"effect: evidence must be one of {EVIDENCE[1:]}, got {m['evidence']!r}")
        if "models" in m and (comp.base or comp.name) not in m["models"]:
            continue
        unit = m.get("unit", entry.get("unit") or "1")
        out.append({"name": str(m["name"]), "parameter": entry["name"], "size": _size(entry, comp),
                    "unit": substitution.get(unit, unit), "coefficient": coef, "step": float(m["step"]),
                    "bounds": [float(b[0]), float(b[1])], "resolution": float(m.get("resolution", 0.0)),
                    "tier": int(m.get("tier", 1)), "requires": list(m.get("requires", [])),
                    "evidence": m.get("evidence", ""), "shared": bool(m.get("shared", True)),
                    "description": entry.get("description", ""), **({"signal": m["signal"]} if "signal" in m else {})})
    return out


def _size(entry: dict, comp) -> int:
    from stewartsim.build.codegen import size_value  # codegen imports this module

    return size_value(entry.get("size", 0), comp.sizes)

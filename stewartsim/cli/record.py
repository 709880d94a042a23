"""``stewartsim record``: a synthetic record and its MAP with hidden effects chosen on the command line.

The record comes from the project's own generators (:func:`stewartsim.studies.tank.synthetic.tank_record`,
:func:`stewartsim.studies.emps.synthetic.emps_record`): the bench's system runs with the effects
named by ``--effect NAME=VALUE`` switched on (magnitudes SI, the units of ``--list-effects``), its
signals get the sensor noise of the rig, and ``<name>.csv`` (units in the header) and
``<name>.map.toml`` are written, ready for ``stewartsim diagnose``. The truth (which effects, which
magnitudes) goes into the MAP as a comment only; the CSV's comment line names the bench, the
seed and the duration, never an effect.

Every option is checked before anything runs: an unknown effect (with the library's close
matches), a magnitude out of the effect's bounds, a count that is not whole, a malformed
``NAME=VALUE``, an output that is a file are bad input (exit status 2) naming the value and
the option it came from.
"""

from __future__ import annotations

import difflib
import math
import os
import shlex
from pathlib import Path

from stewartsim.cli import arg, default_output, output_folder, subcommand
from stewartsim.errors import InputError
from stewartsim.paths import SYSTEMS

__all__ = ["BENCHES", "parse_effects", "make_record"]

#: bench -> the system its records are diagnosed with (and whose library holds its effects)
BENCHES = {"tank": "tank_measured", "emps": "emps"}

_ARGUMENTS = [
    arg("bench", choices=tuple(BENCHES), metavar="BENCH",
        help="tank (systems/tank_measured: the Tank Simulator loop fed a commanded pose) or emps "
             "(systems/emps: the EMPS axis)"),
    arg("--effect", action="append", default=[], metavar="NAME=VALUE",
        help="a hidden effect of the bench's library and its magnitude in SI units (m, rad, N, s, "
             "N.s/m; 1 for a scale error or a count of samples), e.g. screw_lead=0.02 or "
             "backlash_3=2e-4; repeat for more effects; an effect of several components takes "
             "VALUE,VALUE; none: a clean record"),
    arg("--list-effects", action="store_true",
        help="print the bench's effects (name, SI unit, bounds, title) and exit"),
    arg("--duration", type=float, default=None, metavar="SECONDS",
        help="length of the record, s (default 6 for tank, 8 for emps; sampled at 1 kHz)"),
    arg("--seed", type=int, default=0, help="seed of the sensor noise (and of the EMPS reference), >= 0 (default 0)"),
    arg("--multi-axis", action="store_true",
        help="tank: heave, roll and pitch besides the paper's yaw sine (MULTI_AXIS), so that "
             "pose-dependent effects (joint position errors) separate"),
    arg("--backend", choices=("fmu", "numpy"), default="fmu",
        help="fmu: the co-simulation master, every effect (default); numpy: emps only, the exact "
             "EMPS simulator (fast; no backlash, no dead zone)"),
    arg("--no-noise", action="store_true", help="no sensor noise or quantisation"),
    arg("--name", default="record", help="file stem: writes NAME.csv and NAME.map.toml (default record)"),
    arg("--output", help="folder (default: results/<system>/record/ of the checkout)"),
]


def _library(bench: str):
    from stewartsim.diagnosis.effects import library_for_system

    return library_for_system(SYSTEMS / BENCHES[bench])


def _magnitudes(text: str, where: str) -> tuple[float, ...]:
    values = []
    for part in text.split(","):
        try:
            v = float(part)
        except ValueError:
            raise InputError(f"{where}: {part.strip()!r} is not a number (NAME=VALUE, VALUE in SI units)") from None
        if not math.isfinite(v):
            raise InputError(f"{where}: magnitude {part.strip()!r} must be finite")
        values.append(v)
    return tuple(values)


def _check_magnitude(effect, value: float, where: str) -> None:
    lo, hi = effect.bounds
    if not lo <= value <= hi:
        raise InputError(f"{where}: magnitude {value!r} {effect.unit} is outside the bounds of {effect.name!r} "
                         f"[{lo!r}, {hi!r}] {effect.unit} ({effect.title})")
    # a count (controller_delay: whole samples, an Int32 of the FMU) takes whole multiples of its
    # resolution; a finer grid (the servo delay's 1 ms) is only where the fit searches, and the FMU
    # takes any value
    res = effect.resolution
    if res >= 1 and float(res).is_integer() and value % res != 0:
        raise InputError(f"{where}: magnitude {value!r} of {effect.name!r} is a count: it must be a whole "
                         f"multiple of {res:g}" + ("" if effect.unit == "1" else f" {effect.unit}"))


def parse_effects(items, library, *, label: str = "", option: str = "--effect") -> dict[str, float | tuple[float, ...]]:
    """``["NAME=VALUE", ...]`` -> ``{name: magnitude}`` checked against `library`.

    Raises :class:`~stewartsim.errors.InputError` naming the item and `option`: a missing
    ``=``, a value that is not a finite number, an effect the library lacks (with close
    matches), a repeated effect, a magnitude outside the effect's bounds, a count
    (``controller_delay``, samples) that is not whole, the wrong number of components. `label` names the library in messages.

    Examples
    --------
    >>> lib = _library("emps")
    >>> parse_effects(["coulomb=20", "delay=0.002"], lib)
    {'coulomb': 20.0, 'delay': 0.002}
    >>> parse_effects(["colomb=20"], lib, label="emps")
    Traceback (most recent call last):
    ...
    stewartsim.errors.InputError: --effect colomb=20: no effect 'colomb' in the emps library; close matches: coulomb (`stewartsim record BENCH --list-effects` lists them all)
    """
    out: dict[str, float | tuple[float, ...]] = {}
    for item in items:
        where = f"{option} {item}"
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name or not text.strip():
            raise InputError(f"{where}: expected NAME=VALUE (e.g. screw_lead=0.02), SI units")
        if name not in library:
            close = difflib.get_close_matches(name, library.names, n=5, cutoff=0.6)
            raise InputError(f"{where}: no effect {name!r} in the {label + ' ' if label else ''}library; " + (f"close matches: {', '.join(close)}" if close else "no close match")
                             + " (`stewartsim record BENCH --list-effects` lists them all)")
        if name in out:
            raise InputError(f"{where}: effect {name!r} is given twice")
        effect = library[name]
        mags = _magnitudes(text, where)
        if len(mags) != effect.size:
            raise InputError(f"{where}: {name!r} has {effect.size} component(s), got {len(mags)} value(s)")
        for m in mags:
            _check_magnitude(effect, m, where)
        out[name] = mags[0] if len(mags) == 1 else mags
    return out


def list_effects(bench: str, library) -> str:
    """The library's effects, one a line: name, SI unit, bounds, title."""
    rows = [(n, library[n].unit, f"[{library[n].bounds[0]:g}, {library[n].bounds[1]:g}]", library[n].title)
            for n in library.names]
    widths = [max(len(r[k]) for r in rows + [("name", "unit", "bounds", "")]) for k in range(3)]
    lines = [f"effects of {BENCHES[bench]} ({library.source}), magnitudes in SI units:",
             "  ".join(h.ljust(w) for h, w in zip(("name", "unit", "bounds"), widths)) + "  title"]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r[:3], widths)) + "  " + r[3] for r in rows]
    return "\n".join(lines)


def _check_options(args) -> float:
    """The record's duration, s; InputError for an option that does not check."""
    duration = args.duration if args.duration is not None else (6.0 if args.bench == "tank" else 8.0)
    if not (math.isfinite(duration) and duration >= 0.1):
        raise InputError(f"--duration {args.duration!r}: must be a finite number of s >= 0.1 (100 samples at 1 kHz)")
    if args.seed < 0:
        raise InputError(f"--seed {args.seed}: must be >= 0")
    if args.bench == "tank" and args.backend != "fmu":
        raise InputError(f"--backend {args.backend}: the tank records run through the co-simulation master "
                         f"only (--backend fmu)")
    if args.bench != "tank" and args.multi_axis:
        raise InputError(f"--multi-axis: only for the tank bench, not {args.bench}")
    name = args.name
    if not name or name != Path(name).name or name.startswith("."):
        raise InputError(f"--name {name!r}: must be a plain file stem (no folder, not starting with '.')")
    return duration


def _check_backend(bench: str, backend: str, effects, library) -> None:
    """The numpy EMPS simulator has no backlash or dead zone: refuse them there, naming the effect."""
    if bench != "emps" or backend != "numpy":
        return
    import numpy as np

    from stewartsim.studies.emps.diagnosis import EmpsNumpySimulator
    from stewartsim.studies.emps.synthetic import EMPS_NOMINAL

    sim = EmpsNumpySimulator(np.zeros(2), EMPS_NOMINAL)
    for name in effects:
        missing = [p for p in library[name].parameters if not sim.supports(p)]
        if missing:
            raise InputError(f"--effect {name}: the numpy EMPS simulator (--backend numpy) has no "
                             f"{', '.join(missing)}; use --backend fmu")


def make_record(bench: str, effects, *, duration: float, seed: int = 0, multi_axis: bool = False,
                backend: str = "fmu", noise: bool = True, library=None):
    """The bench's synthetic record with `effects` (name -> SI magnitude) on.

    Exactly :func:`~stewartsim.studies.tank.synthetic.tank_record` (``excitation=MULTI_AXIS``
    when `multi_axis`) or :func:`~stewartsim.studies.emps.synthetic.emps_record` with the same
    arguments; only the description (the CSV's comment line) names no effect, so that the
    truth is in the MAP's comment alone.

    Returns
    -------
    stewartsim.diagnosis.synthetic.SyntheticRecord
    """
    library = library if library is not None else _library(bench)
    if bench == "tank":
        from stewartsim.studies.tank.synthetic import MULTI_AXIS, tank_record

        rec = tank_record(effects, duration=duration, seed=seed, noise=noise, library=library,
                          excitation=MULTI_AXIS if multi_axis else None)
        motion = "multi-axis command (MULTI_AXIS)" if multi_axis else "the paper's yaw sine"
        rec.description = f"synthetic Tank Simulator record, {motion}"
    elif bench == "emps":
        from stewartsim.studies.emps.synthetic import emps_record

        rec = emps_record(effects, duration=duration, seed=seed, noise=noise, backend=backend, library=library)
        rec.description = f"synthetic EMPS record, {backend} backend"
    else:
        raise InputError(f"bench {bench!r}: one of {', '.join(BENCHES)}")
    rec.description += (f", {duration:g} s, seed {seed}{'' if noise else ', no sensor noise'}; "
                        f"made by stewartsim record (hidden effects: see the MAP)")
    return rec


def _shown(path: Path) -> str:
    """`path` as the next command should name it: relative to the current folder when inside it."""
    p = Path(os.path.abspath(path))
    try:
        return str(p.relative_to(Path.cwd()))
    except ValueError:
        return str(p)


def _system_argument(system: str) -> str:
    """``systems/<system>`` when that path names the system from here, else the bare name."""
    here = Path("systems") / system
    return str(here) if here.is_dir() and here.resolve() == (SYSTEMS / system).resolve() else system


@subcommand("record", help="write a synthetic record and its MAP with hidden effects chosen on the "
                           "command line (the project's generator), for `stewartsim diagnose`",
            arguments=_ARGUMENTS, examples="""
                stewartsim record tank --list-effects
                stewartsim record tank --effect screw_lead=0.02 --effect backlash_3=2e-4 --duration 6 --seed 1 --multi-axis --output results/tank_measured/example
                stewartsim record emps --effect coulomb=20 --effect delay=0.002 --output /tmp/emps_record""")
def _record(args) -> int:
    """Write a synthetic record of a bench with hidden effects, and its MAP, for `stewartsim diagnose`.

    The bench's system (tank: systems/tank_measured fed the command of systems/tank_simulator;
    emps: systems/emps under its cascade law) runs with the effects named by --effect NAME=VALUE
    switched on, magnitudes in SI units (m, rad, N, s; `--list-effects` gives each effect's unit
    and bounds). Its signals get the rig's sensor noise and are written as NAME.csv (units in the
    header) and NAME.map.toml in --output, with the `stewartsim diagnose` command to run next. The
    hidden effects and magnitudes are in the MAP as a comment only, which the diagnosis never
    reads; the CSV does not name them. The same options and seed give the same record, bit for bit.

    Exit status: 0 done, 1 the run failed, 2 bad input (an unknown effect, a magnitude out of its
    bounds, a malformed NAME=VALUE, an output that is a file, an option that does not apply).
    """
    library = _library(args.bench)
    if args.list_effects:
        print(list_effects(args.bench, library))
        return 0
    duration = _check_options(args)
    effects = parse_effects(args.effect, library, label=BENCHES[args.bench])
    _check_backend(args.bench, args.backend, effects, library)
    system = BENCHES[args.bench]
    folder = output_folder(args.output if args.output else default_output(system, "record"))
    for suffix in (".csv", ".map.toml"):
        if (folder / f"{args.name}{suffix}").is_dir():
            raise InputError(f"--output {folder}: {args.name}{suffix} there is a folder")
    rec = make_record(args.bench, effects, duration=duration, seed=args.seed, multi_axis=args.multi_axis,
                      backend=args.backend, noise=not args.no_noise, library=library)
    csv_path, map_path = rec.write(folder, args.name)
    print(f"record: {_shown(csv_path)} ({rec.time.size} samples, {len(rec.columns)} columns)")
    print(f"MAP:    {_shown(map_path)} (hidden effects in its comment: "
          + (", ".join(f"{k} = {list(v)}" for k, v in rec.truth.items()) or "none") + ")")
    print("next:   " + shlex.join(["stewartsim", "diagnose", _system_argument(system), _shown(csv_path),
                                   "--map", _shown(map_path)]))
    return 0

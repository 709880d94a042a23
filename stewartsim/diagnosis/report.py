"""The diagnosis report: diagnosis.md (result, steps, screening rounds, residual diagnostics), diagnosis.json, plots.

:func:`write_report` writes into one folder (typically ``results/<system>/``):
``diagnosis.md``, ``diagnosis.json`` (:meth:`Diagnosis.to_dict` plus the command, inputs
and units; paths repo-relative), ``residuals.png`` (the residual of every compared signal
before and after) and ``bins.png`` (the residual binned against velocity sign, speed and
position). A study extension adds its JSON entries and a section after the steps table.

SI inside; the markdown and the plots show display units (:mod:`stewartsim.report.units`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

import numpy as np

from stewartsim.data.residuals import rmse
from stewartsim.diagnosis.inputs import report_lines as input_path_lines
from stewartsim.diagnosis.result import Diagnosis
from stewartsim.diagnosis.terms import report_lines as terms_lines
from stewartsim.files import write_json, write_text
from stewartsim.report.figures import new_figure, save_figure
from stewartsim.report.markdown import fmt, heading, image, table
from stewartsim.report.provenance import Provenance, relative
from stewartsim.report.units import display

__all__ = ["MAX_POINTS", "MAX_BIN_SIGNALS", "envelope", "write_report", "plot_residuals", "bin_signals", "plot_bins"]


def _short(name: str) -> str:
    return name.split(".", 1)[1] if "." in name else name


def _relative_paths(obj):
    """`obj` with every absolute path string made repo-relative (committed reports carry none)."""
    if isinstance(obj, Mapping):
        return {k: _relative_paths(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_relative_paths(v) for v in obj]
    if isinstance(obj, (str, Path)) and os.path.isabs(str(obj)):
        return relative(obj)
    return obj


#: samples per drawn line at most (a longer residual is drawn as its min/max envelope)
MAX_POINTS = 2000
#: signals in the binned-residual figure at most (those furthest above their noise floor)
MAX_BIN_SIGNALS = 4


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """`t`, `y` cut to about `max_points` samples, keeping each block's minimum and maximum.

    A line drawn from it looks like the full one at a report's resolution, and draws fast.

    Examples
    --------
    >>> t = np.arange(10000.0)
    >>> tt, yy = envelope(t, np.sin(t), 1000)
    >>> tt.size <= 1000, float(yy.max()) == float(np.sin(t).max())
    (True, True)
    """
    n = y.size
    if n <= max_points:
        return t, y
    k = int(np.ceil(2 * n / max_points))
    m = n // k
    yb, tb = y[:m * k].reshape(m, k), t[:m * k].reshape(m, k)
    lo, hi = np.argmin(yb, axis=1), np.argmax(yb, axis=1)
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    rows = np.arange(m)
    tt = np.column_stack([tb[rows, first], tb[rows, second]]).ravel()
    yy = np.column_stack([yb[rows, first], yb[rows, second]]).ravel()
    return tt, yy


def plot_residuals(diag: Diagnosis, path: Path, units: Mapping[str, str]) -> Path:
    """The residual (measured - simulated) of every signal, nominal and final, the held-out part shaded."""
    n = len(diag.signals)
    t = diag.time - diag.time[0]
    h = 2.8 if n <= 3 else 1.8
    fig, axes = new_figure(n, 1, width=10, height=h * n, sharex=True, squeeze=False)
    for ax, s in zip(axes[:, 0], diag.signals):
        sc, du = display(1.0, units.get(s, ""))
        y = diag.measured[s]
        ax.plot(*envelope(t, sc * (y - diag.nominal_outputs[s])), lw=0.6, color="tab:red", label="nominal model")
        ax.plot(*envelope(t, sc * (y - diag.final_outputs[s])), lw=0.6, color="tab:blue",
                label="after: " + (" + ".join(diag.effects) or "no effect added"))
        c = diag.n_select if diag.n_select is not None and diag.n_select < t.size else t.size - 1
        ax.axvspan(t[diag.n_train], t[c], color="0.95", zorder=-1, label="select (acceptance)")
        if c < t.size - 1:
            ax.axvspan(t[c], t[-1], color="0.85", zorder=-1, label="test (scores only)")
        ax.set_ylabel(f"{_short(s)} residual [{du}]", fontsize=7 if n > 3 else None)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"{diag.system}: residual (measured - simulated) before and after the diagnosis")
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.5 / (h * n), top=1 - 0.6 / (h * n), hspace=0.15)
    return save_figure(fig, path, dpi=110)


def bin_signals(diag: Diagnosis, max_signals: int = MAX_BIN_SIGNALS) -> list[str]:
    """The signals of the binned figure: at most `max_signals`, furthest above their noise floor at the end."""
    def ratio(s):
        return rmse(diag.measured[s], diag.final_outputs[s]) / max(diag.noise.get(s, 0.0), 1e-300)
    keep = set(sorted(diag.signals, key=ratio, reverse=True)[:max_signals])
    return [s for s in diag.signals if s in keep]


def plot_bins(diag: Diagnosis, path: Path, units: Mapping[str, str]) -> Path:
    """The mean residual (95 % bars) per velocity-sign, speed and position bin, nominal and final.

    Only the :func:`bin_signals` (at most :data:`MAX_BIN_SIGNALS`) are drawn; the report's
    residual table has every signal's sign step.
    """
    signals = bin_signals(diag)
    n = len(signals)
    fig, axes = new_figure(n, 3, width=12, height=2.8 * n, squeeze=False)
    for row, s in zip(axes, signals):
        sc, du = display(1.0, units.get(s, ""))
        for rep, color, label in ((diag.nominal_report[s], "tab:red", "nominal"),
                                  (diag.final_report[s], "tab:blue", "after")):
            b = rep.bins
            if b is None:
                continue
            for ax, bins in zip(row, (b.velocity_sign, b.speed, b.position)):
                x = np.arange(len(bins.mean))
                ax.errorbar(x + (0.1 if label == "after" else -0.1), sc * bins.mean,
                            yerr=sc * np.nan_to_num(1.96 * bins.sem), fmt="o", color=color, label=label, ms=3)
                ax.set_xticks(x, bins.labels, rotation=30, fontsize=6)
                ax.set_title(f"{_short(s)} vs {bins.variable}", fontsize=8)
                if bins.variable != "velocity sign":
                    ax.set_xlabel(f"{bins.variable} bin (SI: {'m/s' if bins.variable == 'speed' else 'm'} or rad)",
                                  fontsize=7)
                ax.axhline(0, color="0.5", lw=0.5)
        row[0].set_ylabel(f"mean residual [{du}]")
    axes[0, 0].legend(fontsize=7)
    fig.subplots_adjust(left=0.08, right=0.99, bottom=0.9 / (2.8 * n), top=1 - 0.3 / (2.8 * n), wspace=0.25,
                        hspace=0.75)
    return save_figure(fig, path, dpi=110)


def _disp(units: Mapping[str, str], s: str, v: float) -> str:
    value, du = display(v, units.get(s, ""))
    return f"{fmt(value)} {du}".strip()


def _result_lines(diag: Diagnosis, units: Mapping[str, str]) -> list[str]:
    L = heading("Result")
    if diag.effects:
        for st in diag.accepted:
            e = diag.estimate(st.effect)
            L.append(f"* **{st.title}** (`{st.effect}`): " + ", ".join(
                f"{lab} = {fmt(v, scale=st.display_scale)} {st.display_unit}" for lab, v in zip(st.labels, e)))
    else:
        L.append("* No effect of the library was added.")
    L.append(f"* Stopped because {diag.stop_reason}.")
    if diag.unexplained:
        L.append("* **A residual remains that no effect in the library explains:**")
        L += [f"  * {u.text}." for u in diag.unexplained]
    else:
        L.append("* No unexplained residual: what is left is white or at the noise floor.")
    L.append("")
    c = _test_start(diag)
    where = "test segment (never used to fit or to accept)" if c < diag.time.size else "held-out part"
    for s in diag.signals:
        y = diag.measured[s][c if c < diag.time.size else diag.n_train:]
        k = y.size
        L.append(f"* RMSE of `{s}` on the {where}: {_disp(units, s, rmse(y, diag.nominal_outputs[s][-k:]))} -> "
                 f"{_disp(units, s, rmse(y, diag.final_outputs[s][-k:]))} "
                 f"({100 * diag.rmse_reduction(s, 'test'):.1f} % lower).")
    return L + [""]


def _test_start(diag: Diagnosis) -> int:
    """Index of the first test sample (the record's length when there is no test part)."""
    return diag.n_select if diag.n_select is not None else diag.time.size


def _step_cells(st) -> tuple[str, str]:
    if st.kind == "effect":
        sc = st.display_scale
        est = ", ".join(f"{fmt(v, scale=sc)} [{fmt(lo, scale=sc)}, {fmt(hi, scale=sc)}] {st.display_unit}"
                        for v, (lo, hi) in zip(st.estimate, st.ci95))
        return f"+ {st.title}", est
    if st.kind == "removal":
        return f"- {st.title}", st.reason
    if st.kind == "refit":
        return f"= {st.title}", st.reason
    est = ", ".join(f"{_short(k)} = {fmt(v)}" for k, v in st.calibration.items())
    return (st.title if st.kind == "calibration" else "nominal model"), est


def _steps_lines(diag: Diagnosis) -> list[str]:
    L = heading("Steps")
    L.append("Errors per compared signal: relative error `100 ||y - yhat|| / ||y||` (%), fit / select / test part; "
             "Ljung-Box p of the train residual. Estimates with 95 % intervals (Jacobian scaled by the "
             "residual variance and the effective sample size; a grid search for effects with a resolution).\n")
    header = ["step", "what", "estimate [95 % CI]"]
    for s in diag.signals:
        header += [f"{_short(s)} rel. err. fit / select / test [%]", "LB p"]
    header += ["select gain", "dBIC"]
    rows = []
    for st in diag.steps:
        what, est = _step_cells(st)
        row = [str(st.index), what, est]
        for s in diag.signals:
            test = st.test[s].relative_error if s in st.test else None
            row += [f"{fmt(st.train[s].relative_error)} / {fmt(st.heldout[s].relative_error)} / {fmt(test)}",
                    fmt(st.train[s].ljung_box_p, 2)]
        gain = "" if st.heldout_improvement is None else f"{100 * st.heldout_improvement:+.1f} %"
        rows.append(row + [gain, fmt(st.delta_bic)])
    return L + table(header, rows) + [""]


def _rounds_lines(diag: Diagnosis) -> list[str]:
    L = heading("Screening rounds")
    L.append("Per round: the share of the residual energy each candidate's sensitivity explains beyond the model's "
             "own (one perturbed run each), and what became of it.\n")
    header = ["candidate", "explained", "linear estimate", "fitted", "held-out gain", "t", "dBIC", "status"]
    for k, rnd in enumerate(diag.rounds, 1):
        L.append(f"Round {k}:\n")
        rows = []
        for c in sorted(rnd, key=lambda c: -c.explained):
            lin = ", ".join(fmt(v) for v in c.linear_estimate)
            fit = "" if c.estimate is None else ", ".join(fmt(v) for v in c.estimate)
            gain = "" if c.heldout_improvement is None else f"{100 * c.heldout_improvement:+.1f} %"
            rows.append([c.effect, f"{100 * c.explained:.1f} %", lin, fit, gain, fmt(c.heldout_t, 3),
                         fmt(c.delta_bic), c.status])
        L += table(header, rows) + [""]
    return L


def _residual_cell(key: str, rep, units: Mapping[str, str], s: str) -> str:
    if key == "rmse":
        return _disp(units, s, rep.rmse)
    if key == "relative_error":
        return fmt(rep.relative_error)
    if key == "fit":
        return fmt(rep.fit)
    if key == "lb":
        return fmt(rep.ljung_box.pvalue, 2)
    if key == "neff":
        return f"{rep.ess.n_eff:.0f}"
    if key == "step":
        return _disp(units, s, rep.bins.sign_step) if rep.bins else fmt(None)
    cc = max(rep.cross.values(), key=lambda c: abs(c.peak)) if rep.cross else None
    return fmt(None) if cc is None else f"{cc.peak:+.2f} at {cc.peak_lag} ({_short(cc.name)})"


def _residual_lines(diag: Diagnosis, units: Mapping[str, str]) -> list[str]:
    L = heading("Residual diagnostics, nominal -> final (whole record: a description, not a score)")
    header = ["signal", "RMSE", "relative error [%]", "fit [%]", "Ljung-Box p", "n_eff", "noise floor", "sign step",
              "largest input cross-correlation"]
    rows = []
    for s in diag.signals:
        cells = [" -> ".join(_residual_cell(key, rep, units, s) for rep in (diag.nominal_report[s], diag.final_report[s]))
                 for key in ("rmse", "relative_error", "fit", "lb", "neff", "step", "cc")]
        cells.insert(5, _disp(units, s, diag.noise[s]))
        rows.append([_short(s)] + cells)
    L += table(header, rows) + [""]
    shown = bin_signals(diag)
    words = "" if len(shown) == len(diag.signals) else (
        f"The binned residual shows the {len(shown)} signals furthest above their noise floor after the "
        f"diagnosis ({', '.join(f'`{_short(s)}`' for s in shown)}).\n")
    return L + image("residuals.png", "residual before and after") + ([words] if words else []) + \
        image("bins.png", "binned residual")


def _split_words(diag: Diagnosis) -> str:
    """The three-way split in words: fit, select (acceptance), test (the "after" figures only)."""
    n, a, c = diag.time.size, diag.n_train, _test_start(diag)
    words = (f"Split: samples 0-{a - 1} ({100 * a / n:.0f} %) to fit, {a}-{c - 1} ({100 * (c - a) / n:.0f} %) to "
             f"select (the acceptance tests)")
    if c < n:
        words += (f", {c}-{n - 1} ({100 * (n - c) / n:.0f} %) to test: every \"after\" score of the Result is on "
                  f"the test part, which neither the fits nor the acceptance saw.")
    else:
        words += "; no test part (test_fraction = 0): the \"after\" scores are on the selection part."
    return words


def _apart_lines(diag: Diagnosis) -> list[str]:
    """The "cannot be told apart" section: each pair of candidates the record cannot tell apart (from the notes)."""
    pairs = [n_ for n_ in diag.notes if "cannot be told apart" in n_]
    if not pairs:
        return []
    return heading("Cannot be told apart on this record") + [
        "A result naming one of a pair may be the other, or a mix of both:", ""] + [f"* {n_}" for n_ in pairs] + [""]


def _markdown(diag: Diagnosis, prov: Provenance, units: Mapping[str, str], backend: str, extension) -> str:
    L = heading(f"Diagnosis of `{diag.system}` against measured data", level=1)
    L.append(f"{prov.made_by()} Backend: {backend or 'given simulator'}.")
    L.append(f"Data: `{prov.inputs.get('data', '')}`; map: `{prov.inputs.get('map', '')}`. {diag.time.size} samples. "
             f"{_split_words(diag)} "
             f"{diag.n_simulations} simulations ({diag.n_failed} failed).\n")
    L += _result_lines(diag, units) + _apart_lines(diag) + terms_lines(getattr(diag, "terms", None)) + _steps_lines(diag)
    if extension is not None:
        L += extension.report_lines(diag)
    L += input_path_lines(diag) + _rounds_lines(diag) + _residual_lines(diag, units)
    if diag.notes:
        L += heading("Notes") + [f"* {n_}" for n_ in diag.notes] + [""]
    if prov.fmus:
        L += heading("FMUs") + prov.fmu_table() + [""]
    return "\n".join(L) + "\n"


def write_report(diag: Diagnosis, outdir: str | Path, *, command: str = "", units: Mapping[str, str] | None = None,
                 data: str = "", map_file: str = "", backend: str = "", extension=None) -> dict[str, Path]:
    """Write ``diagnosis.md``, ``diagnosis.json``, ``residuals.png`` and ``bins.png`` into `outdir`.

    Parameters
    ----------
    diag : Diagnosis
    outdir : str or Path
        Typically ``results/<system>/``.
    command : str
        The command that made the report (written into it).
    units : mapping of signal -> SI unit, optional
        For display (m is shown in mm, rad in deg).
    data, map_file, backend : str
        Named in the report (paths are made repo-relative).
    extension : StudyExtension, optional
        Adds its :meth:`report_data` to the JSON and its :meth:`report_lines` after the steps.

    Returns
    -------
    dict of str -> Path
        "markdown", "json" and one entry per plot file name.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    units = dict(units or {})
    data, map_file = (_relative_paths(str(p)) for p in (data, map_file))
    child = _plot_beside(plot_bins, diag, outdir / "bins.png", units)   # on the other core, while this one draws
    plots = {"residuals.png": plot_residuals(diag, outdir / "residuals.png", units)}
    doc = diag.to_dict()
    doc["metadata"] = _relative_paths(doc["metadata"])
    doc.update({"command": command, "data": data, "map": map_file, "backend": backend, "units": units})
    if extension is not None:
        doc.update(extension.report_data())
    write_json(outdir / "diagnosis.json", doc)
    comps = (diag.metadata or {}).get("components", {})
    prov = Provenance(command or "stewartsim.diagnosis.report.write_report", inputs={"data": data, "map": map_file},
                      fmus={f"{name} ({Path(c.get('fmu', '')).name})": c.get("sha256", "") for name, c in comps.items()},
                      elapsed_s=diag.elapsed, settings={"backend": backend})
    write_text(outdir / "diagnosis.md", _markdown(diag, prov, units, backend, extension))
    plots["bins.png"] = _plot_joined(child, plot_bins, diag, outdir / "bins.png", units)
    return {"markdown": outdir / "diagnosis.md", "json": outdir / "diagnosis.json", **plots}


def _plot_beside(plot, diag: Diagnosis, path: Path, units: Mapping[str, str]) -> int | None:
    """Start ``plot(diag, path, units)`` in a forked child process; its pid, or None when not started.

    Drawing a figure is a second of Python on one core; the child draws one while this
    process draws the other and writes the text. Only on POSIX, from the main thread, and
    when no other thread but a daemon one runs (a fork copies no thread, only their locks);
    matplotlib is imported here first, so the child imports none of it.
    """
    import threading

    if not hasattr(os, "fork") or threading.current_thread() is not threading.main_thread() or any(
            not t.daemon for t in threading.enumerate() if t is not threading.main_thread()):
        return None
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401

    pid = os.fork()
    if pid == 0:   # the child: draw, and leave without any of the parent's exit handlers
        code = 1
        try:
            plot(diag, path, units)
            code = 0
        finally:
            os._exit(code)
    return pid


def _plot_joined(pid: int | None, plot, diag: Diagnosis, path: Path, units: Mapping[str, str]) -> Path:
    """The figure of :func:`_plot_beside`'s child once it is done; drawn here without a child or after its failure.

    A failed child is drawn again here, so that its error is raised in this process.
    """
    if pid is not None:
        _, status = os.waitpid(pid, 0)
        if os.waitstatus_to_exitcode(status) == 0:
            return path
    return plot(diag, path, units)

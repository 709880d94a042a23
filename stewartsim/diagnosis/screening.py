"""Screening: rank the candidate effects by how much of the residual their output sensitivity explains.

Per candidate component one perturbed run gives the output sensitivity S (weighted, train
part). Regressed together with the model's own sensitivities (its calibrations and the
effects already in, from the last fit's Jacobian where it has them) against the residual r,
S explains a fraction of the residual energy beyond what the model's own slots explain;
candidates are ranked by it. A candidate whose S lies in the span of the model's (R^2 above
``collinear``) is indistinguishable from the model and is not fitted; two candidates whose
sensitivities lie in each other's span are indistinguishable from each other
(:func:`equivalent`). With more candidate columns than ``sparse_above`` (a library of every
marked effect, per leg), :func:`stewartsim.diagnosis.selection.select` then picks the few
that explain the residual together (orthogonal matching pursuit over all columns at once),
names look-alikes and breaks a Coulomb-vs-delay tie on the velocity-sign evidence; only
its picks stay "screened".
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from stewartsim.diagnosis import selection, staircase
from stewartsim.diagnosis.engine import Model, Slot
from stewartsim.diagnosis.result import Candidate

if TYPE_CHECKING:
    from stewartsim.diagnosis.engine import Engine, Evaluation

__all__ = ["perturbed", "sensitivities", "screen", "equivalent"]


def perturbed(model: Model, slot: Slot) -> tuple[Model, float]:
    """`model` with `slot` moved by one step (inward at a bound), and the move."""
    cur = model.get(slot)
    d = slot.scale if slot.resolution == 0 else max(slot.resolution, slot.scale)
    if cur + d > slot.hi:
        d = -d
    if cur + d < slot.lo:
        d = 0.5 * (slot.hi - cur) if slot.hi > cur else 0.5 * (slot.lo - cur)
    m = model.copy()
    m.set(slot, cur + d)
    return m, d


def sensitivities(eng: Engine, pairs: Sequence[tuple[Model, Slot]], r0: np.ndarray) -> list[np.ndarray | None]:
    """Weighted output sensitivities ``-dr/dx`` (train part) of each (model, slot), one run each."""
    moves = [perturbed(m, s) for m, s in pairs]
    outs = eng.run_many([m for m, _ in moves], stop=eng.ntr)
    return [None if out is None or d == 0 else (r0 - eng.train_vec(out)) / d
            for out, (_, d) in zip(outs, moves)]


def screen(eng: Engine, ev: Evaluation) -> tuple[list[Candidate], dict]:
    """Rank the candidates by the residual energy their sensitivity explains (see the module docstring).

    Returns
    -------
    candidates : list of Candidate
        Every effect not in the model, with ``explained``, ``linear_estimate`` and a status
        ("screened" for those the fit may take).
    perp : dict of str -> ndarray
        Screened effect -> its sensitivity columns orthogonal to the model's (for
        :func:`equivalent`).

    Also sets ``eng.start_moves``: for each screened effect, the moves of the model's own
    slots in the joint regression (a start for the fit).
    """
    r0 = eng.train_vec(ev.outputs)
    eng.sparse_support = []  # set again by a sparse selection of this round
    eng.alternatives = {}  # look-alikes fitted beside the picks (selection.select)
    base_slots = eng.cal_slots()
    for name in ev.model.effects:
        base_slots += eng.effect_slots(name, fixed_discrete=True)
    # the model's own sensitivities: from the last fit's Jacobian where it has them (S = -J / scale)
    fit = ev.fit_info or {}
    J = (fit.get("info") or {}).get("jac")
    known = {s.key: k for k, s in enumerate(fit.get("cont", []))} if J is not None else {}
    eng.set_phase("screening")
    cands: list[Candidate] = []
    jobs: list[tuple] = []          # (model, slot, owner)
    for s in base_slots:
        if s.key not in known:
            jobs.append((ev.model, s, "base"))
    for e in eng.lib:
        if e.name in ev.model.effects:
            continue
        c = Candidate(effect=e.name)
        cands.append(c)
        if eng.available[e.name]:
            c.status = f"not in this simulator ({', '.join(eng.available[e.name])})"
            continue
        unmet = [q for q in e.requires if not eng.present(q, ev.model)]
        if unmet:
            c.status = f"requires {', '.join(unmet)} in the model first"
            continue
        m = ev.model.copy()
        m.effects[e.name] = np.full(e.size, e.off)
        step = e.step
        if e.evidence == "staircase":  # its column is taken at the quantum the search finds
            found = staircase.search(eng, ev, e)
            if found.why:
                c.status = f"no staircase in the residual: {found.why}"
                continue
            eng.searched[e.name], step = found, found.quantum
            eng.notes.append(f"{e.name}: the staircase search finds a quantum of {found.quantum:.6g} {e.unit}, "
                             f"which removes {100 * found.explained:.3g} % of the train residual energy "
                             f"(the loop's answer fitted with FIR R^2 = {found.r2:.4f})")
        for j in range(e.size):
            jobs.append((m, Slot("eff", e.name, j, step, e.bounds[0], e.bounds[1], e.resolution), c))
    cols_all = sensitivities(eng, [(m, sl) for m, sl, _ in jobs], r0)
    cols, labels, used = [], [], []
    eng.start_moves = {}
    for s in base_slots:
        if s.key in known:
            col = -J[:, known[s.key]] / s.scale
        else:
            col = next(cc for (m, sl, o), cc in zip(jobs, cols_all) if o == "base" and sl.key == s.key)
        if col is not None and np.any(col != 0):
            cols.append(col)
            used.append(s)
            labels.append(s.name if s.kind == "cal" else eng.lib[s.name].labels[s.j])
    B = np.column_stack(cols) if cols else np.zeros((r0.size, 0))
    Q = np.linalg.qr(B)[0] if cols else B
    r_perp = r0 - Q @ (Q.T @ r0)
    rss0 = float(r0 @ r0)
    perp = {}
    for c in cands:
        if c.status != "not fitted":
            continue
        e = eng.lib[c.effect]
        S = [cc for (m, sl, o), cc in zip(jobs, cols_all) if o is c]
        if any(x is None for x in S):
            c.status = "the perturbed run failed"
            continue
        S = np.column_stack(S)
        norms = np.linalg.norm(S, axis=0)
        if not np.any(norms > 0):
            c.status = "no effect on the compared outputs here (zero sensitivity)"
            continue
        Sp = S - Q @ (Q.T @ S)
        r2 = 1.0 - np.linalg.norm(Sp, axis=0) ** 2 / np.maximum(norms ** 2, 1e-300)
        if np.all(r2 > eng.cfg.collinear):
            beta = np.linalg.lstsq(B, S, rcond=None)[0]
            contrib = np.abs(beta).max(axis=1) * np.linalg.norm(B, axis=0)
            names = [labels[k] for k in np.argsort(-contrib) if contrib[k] > 0.2 * contrib.max()][:4]
            c.status = f"indistinguishable from the model ({', '.join(names)}; R^2 = {r2.min():.4f})"
            continue
        beta = np.linalg.lstsq(Sp, r_perp, rcond=None)[0]
        c.explained = float(np.sum((Sp @ beta) ** 2) / rss0) if rss0 > 0 else 0.0
        c.linear_estimate = tuple(float(e.off + x) for x in beta)
        c.status = "screened"
        perp[e.name] = Sp
        if cols:  # the model's own slots move too in the joint regression: a start for the fit
            gamma = np.linalg.lstsq(B, r0 - S @ beta, rcond=None)[0]
            eng.start_moves[e.name] = {s_.key: float(g) for s_, g in zip(used, gamma)}
    if sum(p.shape[1] for p in perp.values()) > eng.cfg.sparse_above:  # many candidates: pick them together
        selection.select(eng, ev, cands, perp, r_perp, rss0)
    for c in cands:  # a staircase starts (and stays) at its searched quantum, not at a linear estimate
        if c.effect in eng.searched and c.status == "screened":
            c.linear_estimate = (eng.searched[c.effect].quantum,)
    return cands, perp


def equivalent(eng: Engine, a: str, b: str, perp: dict) -> bool:
    """True when the record cannot tell effect `a` from `b` (R^2 of one's sensitivity on the other's above ``collinear``)."""
    A, B = perp.get(a), perp.get(b)
    if A is None or B is None:
        return False
    Q, _ = np.linalg.qr(B)
    res = A - Q @ (Q.T @ A)
    na = np.linalg.norm(A, axis=0)
    return bool(np.all(1.0 - np.linalg.norm(res, axis=0) ** 2 / np.maximum(na ** 2, 1e-300) > eng.cfg.collinear))

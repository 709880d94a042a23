"""Refinement of the final model: drop what the others made superfluous, swap picks for their look-alikes.

The loop of :func:`~stewartsim.diagnosis.diagnose.diagnose` adds one effect (or one joint fit
of the sparse screening's picks) at a time, each chosen against the model of its round. An
early pick can be a look-alike of the truth that fitted as well while the other effects were
still missing (a leg's length offset for its base joint radius, within a BIC of 1 or 2) but
not once they are in, or an effect the later ones made superfluous that no recheck took
out. After ``diagnose._simplify``, and only after a sparse screening (``eng.lookalike_pairs``
non-empty: a small library's diagnosis is left as it is), :func:`refine` looks at the final
model as a whole:

1. **backward elimination** (:func:`eliminate`): each effect of the model within
   :data:`WEAK_SD` standard deviations of off is dropped and the rest refitted; of those
   whose return fails the acceptance tests (:func:`~stewartsim.diagnosis.acceptance.compare`,
   added last to the others), the one with the highest BIC goes out (a "removal" step), and
   the model without it is looked at again;
2. **swap search** (:func:`swap`): each continuous effect is replaced by each of its
   look-alikes (the sparse screening's pairs, ``eng.lookalike_pairs``, and the look-alikes of
   those) in one joint refit of the model, the look-alike started at the magnitude that
   reproduces the effect's contribution (one perturbed run). A swap is taken when the
   look-alike passes the acceptance tests added last to the others and the BIC drops by at
   least :data:`~stewartsim.diagnosis.diagnose.BIC_TIE` (a removal step and an effect step);
   a look-alike that passes within ``BIC_TIE`` of the model is named as not told apart;
3. after a swap, the backward elimination again (what the look-alike makes superfluous).

Each change is noted in ``eng.notes``. SI inside; residuals weighted as in the engine.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from stewartsim.diagnosis import acceptance, fitting
from stewartsim.diagnosis.diagnose import BIC_TIE, step_result
from stewartsim.diagnosis.result import Candidate

if TYPE_CHECKING:
    from stewartsim.diagnosis.engine import Engine, Evaluation, Model

__all__ = ["WEAK_SD", "refine", "eliminate", "swap"]

#: an effect further than this many standard deviations from off is plainly needed: not refitted without it
WEAK_SD = 10.0


def refine(eng: Engine, current: Evaluation, steps: list, extension) -> Evaluation:
    """The final model refined (see the module docstring); `current` itself without a sparse screening.

    Parameters
    ----------
    eng : Engine
    current : Evaluation
        The model after :func:`~stewartsim.diagnosis.diagnose._simplify`.
    steps : list of StepResult
        Removal and effect steps are appended.
    extension : StudyExtension or None

    Returns
    -------
    Evaluation
    """
    if not getattr(eng, "lookalike_pairs", set()) or not current.model.effects:
        return current
    without: dict = {}
    current = eliminate(eng, current, steps, extension, without)
    n = len(steps)
    current = swap(eng, current, steps, extension, without)
    if len(steps) > n:  # a swap: what the look-alike makes superfluous goes too
        current = eliminate(eng, current, steps, extension, without)
    return current


def _key(model: Model) -> tuple:
    """The effects of `model`, sorted: the key of its refits in the cache."""
    return tuple(sorted(model.effects))


def _refit(eng: Engine, model: Model, free: str | None = None) -> Evaluation | None:
    """`model` refitted from its values: the calibrations and its continuous effects (and `free`'s grid)."""
    return fitting.fit(eng, model, eng.slots_of(model, free=free))


def _without(eng: Engine, current: Evaluation, name: str, cache: dict) -> Evaluation | None:
    """`current` without effect `name`, refitted (from the current values); None when another effect requires it."""
    m = current.model.copy()
    del m.effects[name]
    lib = eng.lib
    if any(not eng.present(q, m) for n in m.effects for q in lib[n].requires):
        return None
    key = (_key(current.model), name)
    if key not in cache:
        eng.set_phase(f"refine: without {name}")
        cache[key] = _refit(eng, m)
    return cache[key]


def _removal(eng: Engine, steps: list, ev: Evaluation, name: str, reason: str, extension) -> None:
    """Append the "removal" step of effect `name` (model `ev` after it) to `steps`."""
    step = step_result(eng, len(steps), "removal", ev, screening=[], extension=extension)
    step.effect, step.title = name, f"{eng.lib[name].title} removed"
    step.reason = reason
    steps.append(step)


def _weak(eng: Engine, current: Evaluation) -> list[str]:
    """The effects of `current` with a component within ``WEAK_SD`` standard deviations of off (the others are plainly needed)."""
    ci = fitting.intervals(eng, current)
    out = []
    for name, v in current.model.effects.items():
        e = eng.lib[name]
        for j, x in enumerate(v):
            lo, hi = ci.get(("eff", name, j), (math.nan, math.nan))
            if not abs(x - e.off) > WEAK_SD * (hi - lo) / (2 * fitting.Z95):
                out.append(name)
                break
    return out


def eliminate(eng: Engine, current: Evaluation, steps: list, extension, cache: dict | None = None) -> Evaluation:
    """Backward elimination: drop effects that fail the acceptance tests when added last to the rest.

    Each round refits the model without each of its weak effects (:func:`_weak`); of those
    whose return fails :func:`~stewartsim.diagnosis.acceptance.compare`, the one with the
    highest ``delta_bic`` goes out (a "removal" step, a note) and the next round starts from
    the model without it. `cache` keeps the refits (the swap search uses them).
    """
    cache = {} if cache is None else cache
    lib = eng.lib
    while current.model.effects:
        worst = None
        for name in _weak(eng, current):
            ev_wo = _without(eng, current, name, cache)
            if ev_wo is None:
                continue
            back = acceptance.compare(eng, ev_wo, current, lib[name].size)
            if back["reasons"] and (worst is None or back["delta_bic"] > worst[2]["delta_bic"]):
                worst = (name, ev_wo, back)
        if worst is None:
            return current
        name, ev_wo, back = worst
        why = "; ".join(back["reasons"])
        _removal(eng, steps, ev_wo, name, f"final backward elimination: added last to the others: {why}", extension)
        steps[-1].heldout_improvement, steps[-1].heldout_t = -back["improvement"], -back["t"]
        steps[-1].delta_bic = -back["delta_bic"]
        eng.notes.append(f"{name} removed by the final backward elimination: added last to "
                         f"{', '.join(ev_wo.model.effects) or 'the nominal model'} it fails the tests ({why})")
        current = ev_wo
    return current


def _start(eng: Engine, current: Evaluation, base: Evaluation, name: str) -> np.ndarray:
    """A start for look-alike `name` in the place of what `base` lacks: the magnitude that best reproduces
    the change from `base` to `current` along its sensitivity (one perturbed run), in bounds."""
    e = eng.lib[name]
    start = fitting.initial(e, Candidate(effect=name))
    if e.size != 1:
        return start
    out = eng.run(base.model.with_effect(name, start), stop=eng.ntr)
    if out is None:
        return start
    r0 = eng.train_vec(base.outputs)
    s = (r0 - eng.train_vec(out)) / (start[0] - e.off)
    ss = float(s @ s)
    if not ss > 0:
        return start
    return np.array([float(np.clip(e.off + float(s @ (r0 - eng.train_vec(current.outputs))) / ss, *e.bounds))])


def _look_alikes(eng: Engine, name: str) -> set[str]:
    """The look-alikes of `name` in the sparse screening's pairs, and theirs (a pick's look-alikes look alike)."""
    pairs = getattr(eng, "lookalike_pairs", set())
    one = {x for p in pairs if name in p for x in p}
    return {x for p in pairs if p & one for x in p} - {name}


def _try(eng: Engine, current: Evaluation, a: str, gone: set) -> list[tuple]:
    """Each look-alike c of effect `a` (not in `gone`) in its place, the model refitted jointly: (c, fit, its
    tests against `current`)."""
    lib = eng.lib
    alts = sorted(c for c in _look_alikes(eng, a) - set(current.model.effects) - gone if lib[c].resolution == 0)
    m = current.model.copy()
    del m.effects[a]
    alts = [c for c in alts if all(eng.present(q, m) for q in lib[c].requires)]
    if not alts:
        return []
    eng.set_phase(f"refine: {a} taken out")
    base = eng.evaluate(m)  # the model without `a`, not refitted: the start of each look-alike
    if base is None:
        return []
    tried = []
    for c in alts:
        eng.set_phase(f"refine: {c} for {a}")
        mc = m.with_effect(c, _start(eng, current, base, c))
        ev = _refit(eng, mc, free=c)
        if ev is not None:
            tried.append((c, ev, acceptance.compare(eng, current, ev, lib[c].size - lib[a].size)))
    return tried


def swap(eng: Engine, current: Evaluation, steps: list, extension, cache: dict | None = None) -> Evaluation:
    """Swap search: each effect replaced by each of its look-alikes in a joint refit (see the module docstring).

    A look-alike whose model is within ``BIC_TIE`` of `current` or better is tested added last
    to the others (the model without the effect refitted: :func:`_without`). An effect removed
    in an earlier step is not swapped back in.
    """
    cache = {} if cache is None else cache
    lib = eng.lib
    done: set = set()
    todo = [a for a in current.model.effects if lib[a].resolution == 0]
    while todo:
        a = todo.pop(0)
        done.add(a)
        # an effect taken out before (superfluous beside the others) does not come back in a swap
        tried = _try(eng, current, a, {st.effect for st in steps if st.kind == "removal"})
        close = [t for t in tried if t[2]["delta_bic"] < BIC_TIE]
        ev_wo = _without(eng, current, a, cache) if close else None
        added = {c: acceptance.compare(eng, ev_wo, ev, lib[c].size) for c, ev, _ in close} if ev_wo else {}
        passing = [t for t in close if t[0] in added and not added[t[0]]["reasons"]]
        best = min(passing, key=lambda t: t[2]["delta_bic"]) if passing else None
        if best is not None and best[2]["delta_bic"] <= -BIC_TIE:
            c, ev, vs = best
            why = f"the BIC drops by {-vs['delta_bic']:.3g} (>= {BIC_TIE:g})"
            _removal(eng, steps, ev, a, f"final swap search: its look-alike {c} in its place: {why}", extension)
            steps.append(step_result(eng, len(steps), "effect", ev, effect=lib[c], ci=fitting.intervals(eng, ev),
                                     screening=[], tests=added[c], extension=extension))
            eng.notes.append(f"{a} replaced by its look-alike {c} (final swap search, the model refitted jointly): "
                             f"{c} passes added last to the others and {why}")
            current = ev
            done.add(c)
            todo = [x for x in current.model.effects if x not in done and lib[x].resolution == 0]
            continue
        apart = []
        for c, ev, vs in tried:
            gap = vs["delta_bic"]
            if c in added and not added[c]["reasons"] and abs(gap) < BIC_TIE:
                eng.notes.append(f"{a} and {c} cannot be told apart on this record: in the final model's joint "
                                 f"refit {c} in place of {a} passes too, their BICs are {gap:+.3g} apart "
                                 f"(< {BIC_TIE:g}); a result naming {a} may be {c}")
            else:
                fails = added[c]["reasons"] if c in added else []
                apart.append(f"{c} (BIC {gap:+.3g}" + ("; added last: " + "; ".join(fails) if fails else "") + ")")
        if apart:
            eng.notes.append(f"final swap search: {a} kept; in its place in a joint refit " + ", ".join(apart))
    return current

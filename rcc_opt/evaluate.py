"""Evaluate a given support on a spec's cases: spec -> model -> result.

The cases are the spec's explicit ``[[errors.case]]`` tables, else the corners, edge midpoints
and centre of the error box; with a friction range each case is evaluated at both extremes, and
with peg or hole diameter bands at both clearance extremes (largest peg in the smallest hole,
smallest peg in the largest hole), as ``design`` certifies them (RobustProblem.radii).
"""
from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np

from .model.cases import CaseResults, case_record, evaluate_cases
from .numfmt import num
from .spec import Spec


#: the JSON keys of a support record (design.json, evaluation.json, yield.json) by variable
RECORD_KEYS = {"Kx": "Kx_N_per_mm", "Kt": "Ktheta_Nmm_per_rad", "Lg": "Lg_mm"}


@dataclass(frozen=True)
class Support:
    """An RCC support: K_x (N/mm), K_theta (N mm/rad), L_g (mm above the peg tip)."""

    Kx: float
    Kt: float
    Lg: float

    def record(self) -> dict:
        return {RECORD_KEYS[k]: getattr(self, k) for k in RECORD_KEYS}


@dataclass(frozen=True)
class Evaluation:
    """Result of `evaluate`: the support, the cases and notes on choices made for the user."""

    spec: Spec
    support: Support
    cases: CaseResults
    notes: tuple[str, ...]

    def summary(self) -> dict:
        """How many cases fail, and why (a case fails when it does not cross the chamfer, wedges
        [49], jams or leaves the model's validity: CaseResults.success, as `yield` counts), with
        the worst peak forces of the cases that cross the chamfer (None when none does)."""
        c = self.cases
        bad = ~c.success()
        crossed = c.chamfer_crossed
        worst = lambda a: float(np.nanmax(a[crossed])) if crossed.any() else None  # noqa: E731
        return {"cases": len(c), "failing": int(bad.sum()),
                "chamfer_not_crossed": int((~crossed).sum()), "wedging": int(c.wedging.sum()),
                "jamming": int(c.jamming.sum()),
                "model_invalid": int((crossed & ~c.model_valid).sum()),
                "worst_peak_contact_force_N": worst(c.peak_contact_force),
                "worst_peak_insertion_force_N": worst(c.peak_insertion_force)}

    def verdict(self) -> str:
        """One line: the summary in words (printed by `evaluate` and `report`)."""
        s = self.summary()
        n = f"{s['cases']} case{'' if s['cases'] == 1 else 's'}"
        if s["worst_peak_contact_force_N"] is None:
            return f"{n}, {'it does not cross' if s['cases'] == 1 else 'none crosses'} the chamfer"
        why = ", ".join(f"{s[k]} {w}" for k, w in (
            ("chamfer_not_crossed", "not crossing the chamfer"), ("wedging", "wedging"),
            ("jamming", "jamming"), ("model_invalid", "outside the model's validity")) if s[k])
        return (f"{n}, {s['failing']} failing" + (f" ({why})" if why else "")
                + f"; worst peak contact force {s['worst_peak_contact_force_N']:.4g} N")

    def record(self) -> dict:
        """The `evaluate --json` document.  Each case says whether its l2' lies past the hole
        depth (``l2p_past_depth``, :func:`past_depth`; the console and the report mark the cell),
        and ``notes`` holds every note: what parsing the spec assumed, then :attr:`notes`, then
        what that mark means when a case has it."""
        depth = self.spec.depth
        cases = [case_record(self.cases, i) for i in range(len(self.cases))]
        for c in cases:
            c["l2p_past_depth"] = past_depth(c, depth)
        return {"support": self.support.record(), "depth_mm": depth, "cases": cases,
                "summary": self.summary(),
                "notes": [*self.spec.notes, *self.notes, *past_depth_notes(cases, depth)]}


def clearance_varies(cases) -> bool:
    """Whether case records (evaluate's or verify's rows) have more than one clearance ratio
    (peg or hole diameter bands): then tables show a c column."""
    return len({c["clearance_ratio"] for c in cases}) > 1


PAST_DEPTH = " (past depth)"  # marks an l2' cell past the hole depth (console and report)


def past_depth(case: dict, depth: float) -> bool:
    """Whether a case record's l2' [24] lies past the hole depth: the two-point contact then
    lasts to the end of the insertion, and l2' is only where it would end in a deeper hole (a
    review found "869" printed for a 30 mm hole)."""
    v = case.get("l2p_mm")
    return v is not None and v > depth


def l2p_text(case: dict, depth: float, text: str) -> str:
    """A table cell ``text`` of a case record's l2', marked when it is :func:`past_depth`."""
    return text + PAST_DEPTH if past_depth(case, depth) else text


def past_depth_note(depth_text: str) -> str:
    """What the mark means, for a hole ``depth_text`` deep (console line, report caption)."""
    return (f"l2' past depth: the two-point contact lasts to the hole depth {depth_text}, and "
            f"l2' is where it would end in a deeper hole")


def past_depth_notes(cases: list, depth: float) -> list[str]:
    """[:func:`past_depth_note`] when a case record of ``cases`` is :func:`past_depth` in a hole
    ``depth`` mm deep, else [] (evaluation.json's notes, the console, the report's caption)."""
    return ([past_depth_note(f"{num(depth)} mm")] if any(past_depth(c, depth) for c in cases)
            else [])


def spec_support(spec: Spec) -> tuple[Support, list[str]]:
    """The spec's support; a range is replaced by its geometric (stiffness) or arithmetic (L_g)
    midpoint, with a note saying so."""
    notes = []
    vals = {}
    for key, name, geo in (("lateral_stiffness", "Kx", True), ("angular_stiffness", "Kt", True),
                           ("compliance_center", "Lg", False)):
        iv = getattr(spec, key)
        vals[name] = iv.lo if iv.fixed else (iv.geomid if geo else iv.mid)
        if not iv.fixed:
            notes.append(f"support.{key} is a range [{iv.lo:g}, {iv.hi:g}]; evaluated at its "
                         f"{'geometric ' if geo else ''}midpoint {vals[name]:.6g} "
                         f"(run `design` to choose it)")
    return Support(**vals), notes


def box_cases(spec: Spec) -> np.ndarray:
    """(eps0, theta0) cases: explicit ones, else box corners, edge midpoints and centre."""
    if spec.cases:
        return np.array(spec.cases, float)
    e, t = spec.lateral_error, spec.angular_error
    es = sorted({e.lo, e.mid, e.hi})
    ts = sorted({t.lo, t.mid, t.hi})
    return np.array([(a, b) for a in es for b in ts], float)


def evaluate_spec(spec: Spec, support: Support | None = None) -> Evaluation:
    notes: list[str] = []
    if support is None:
        support, notes = spec_support(spec)
    cases = box_cases(spec)
    mus = sorted({spec.friction.lo, spec.friction.hi})
    radii = list(dict.fromkeys(spec.clearance_radii))  # one pair when both diameters are fixed
    if len(radii) > 1:
        c_lo, c_hi = spec.clearance_ratio.as_tuple()
        bands = [k for k in ("peg", "hole") if not getattr(spec, f"{k}_diameter").fixed]
        what = ("the peg and hole diameters are tolerance bands" if len(bands) == 2
                else f"the {bands[0]} diameter is a tolerance band")
        notes.append(f"{what}: every case is evaluated at "
                     f"the smallest clearance (peg {2 * radii[0][0]:.6g} mm in hole "
                     f"{2 * radii[0][1]:.6g} mm, c = {c_lo:.4g}) and at the largest (peg "
                     f"{2 * radii[1][0]:.6g} mm in hole {2 * radii[1][1]:.6g} mm, c = {c_hi:.4g})")
    # case-major, then friction, then clearance
    k = len(mus) * len(radii)
    eps0 = np.repeat(cases[:, 0], k)
    theta0 = np.repeat(cases[:, 1], k)
    mu = np.tile(np.repeat(mus, len(radii)), len(cases))
    r = np.tile([a for a, _ in radii], len(cases) * len(mus))
    R = np.tile([b for _, b in radii], len(cases) * len(mus))
    if spec.payload is not None:
        # the payload's static sag shifts the rest pose, as in design (RobustProblem.sag)
        from .design.seed import payload_sag

        de, dt = payload_sag(spec, support.Kx, support.Kt, support.Lg)
        eps0, theta0 = eps0 + de, theta0 + dt
        notes = [*notes, f"payload sag included: the rest pose moves by {de:.4g} mm and "
                         f"{math.degrees(dt):.4g} deg, so each case's eps0 and theta0 below are "
                         f"the spec's error plus the sag"]
    res = evaluate_cases(r=r, R=R, chamfer_width=spec.chamfer_width,
                         chamfer_angle=spec.chamfer_angle, depth=spec.depth, mu=mu, Kx=support.Kx,
                         Kt=support.Kt, Lg=support.Lg, eps0=eps0, theta0=theta0,
                         max_insertion_force=spec.max_insertion_force)
    return Evaluation(spec=spec, support=support, cases=res, notes=tuple(notes))

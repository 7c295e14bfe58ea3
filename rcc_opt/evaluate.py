"""Evaluate a given support on a spec's cases: spec -> model -> result.

The cases are the spec's explicit ``[[errors.case]]`` tables, else the corners, edge midpoints
and centre of the error box; with a friction range each case is evaluated at both extremes.
Dimensions are the nominal (mid-band) peg and hole diameters.
"""
from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np

from .model.cases import CaseResults, case_record, evaluate_cases
from .spec import Spec


@dataclass(frozen=True)
class Support:
    """An RCC support: K_x (N/mm), K_theta (N mm/rad), L_g (mm above the peg tip)."""

    Kx: float
    Kt: float
    Lg: float

    def record(self) -> dict:
        return {"Kx_N_per_mm": self.Kx, "Ktheta_Nmm_per_rad": self.Kt, "Lg_mm": self.Lg}


@dataclass(frozen=True)
class Evaluation:
    """Result of `evaluate`: the support, the cases and notes on choices made for the user."""

    spec: Spec
    support: Support
    cases: CaseResults
    notes: tuple[str, ...]

    def record(self) -> dict:
        """The `evaluate --json` document."""
        return {"support": self.support.record(),
                "cases": [case_record(self.cases, i) for i in range(len(self.cases))],
                "notes": list(self.notes)}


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
    eps0 = np.repeat(cases[:, 0], len(mus))
    theta0 = np.repeat(cases[:, 1], len(mus))
    if spec.payload is not None:
        # the payload's static sag shifts the rest pose, as in design (RobustProblem.sag)
        from .design.seed import payload_sag

        de, dt = payload_sag(spec, support.Kx, support.Kt, support.Lg)
        eps0, theta0 = eps0 + de, theta0 + dt
        notes = [*notes, f"payload sag included: the rest pose moves by {de:.4g} mm and "
                         f"{math.degrees(dt):.4g} deg, so each case's eps0 and theta0 below are "
                         f"the spec's error plus the sag"]
    mu = np.tile(mus, len(cases))
    res = evaluate_cases(r=spec.r_nominal, R=spec.R_nominal, chamfer_width=spec.chamfer_width,
                         chamfer_angle=spec.chamfer_angle, depth=spec.depth, mu=mu, Kx=support.Kx,
                         Kt=support.Kt, Lg=support.Lg, eps0=eps0, theta0=theta0,
                         max_insertion_force=spec.max_insertion_force)
    return Evaluation(spec=spec, support=support, cases=res, notes=tuple(notes))

"""`verify`: the closed forms against the independent exact-geometry solver, case by case."""
from __future__ import annotations

import numpy as np

from .evaluate import evaluate_spec
from .spec import Spec


def _rel(a, b):
    if a is None or b is None or not np.isfinite(a) or not np.isfinite(b):
        return None if (a is None) != (b is None) or a is None else float(abs(a - b))
    return float(abs(a - b) / max(abs(b), 1e-12))


def compare_case(res, i, exact) -> dict:
    """Differences between closed-form case ``i`` of ``res`` and an ExactResult."""
    closed = res.configurations(i)
    ex = list(exact.configurations)
    if len(ex) > 1 and ex[0] == "free" and ex[1] in ("chamfer", "blocked"):
        ex = ex[1:]  # the closed forms start at first contact; the approach before it is free
    l2c, l2pc = res.l2[i], res.l2p[i]
    depth = float(res.depth[i])
    l2pc = min(l2pc, depth)  # both sides report l2' within the hole: clipped to its depth
    l2pe = None if exact.l2p is None else min(float(exact.l2p), depth)
    return {
        "eps0_mm": float(res.eps0[i]), "theta0_rad": float(res.theta0[i]),
        "mu": float(res.frame.mu[i]),
        "same_sequence": closed == ex,
        "sequence": " > ".join(closed) + " | " + " > ".join(ex),
        "l2_rel": _rel(None if np.isnan(l2c) else float(l2c), exact.l2),
        "l2p_rel": _rel(None if np.isnan(l2pc) else float(l2pc), l2pe),
        "peak_Fz_closed_N": float(res.peak_insertion_force[i]),
        "peak_Fz_exact_N": float(exact.peak_insertion_force),
        "peak_Fz_rel": _rel(float(res.peak_insertion_force[i]), exact.peak_insertion_force),
        "peak_f_closed_N": float(res.peak_contact_force[i]),
        "peak_f_exact_N": float(exact.peak_contact_force),
        "peak_f_rel": _rel(float(res.peak_contact_force[i]), exact.peak_contact_force),
    }


def verify_spec(spec: Spec) -> list[dict]:
    """Run the closed forms and the exact solver on the spec's cases; one row of differences each."""
    from .exact import simulate_exact

    ev = evaluate_spec(spec)
    res, s = ev.cases, ev.support
    rows = []
    for i in range(len(res)):
        ex = simulate_exact(r=spec.r_nominal, R=spec.R_nominal, chamfer_width=spec.chamfer_width,
                            chamfer_angle=spec.chamfer_angle, depth=spec.depth,
                            mu=float(res.frame.mu[i]), Kx=s.Kx, Kt=s.Kt, Lg=s.Lg,
                            eps0=float(res.eps0[i]), theta0=float(res.theta0[i]))
        rows.append(compare_case(res, i, ex))
    return rows

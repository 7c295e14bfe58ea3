"""`verify`: the closed forms against the independent exact-geometry solver, case by case."""
from __future__ import annotations

import numpy as np

from .evaluate import evaluate_spec
from .spec import Spec


def _rel(a, b):
    """|a - b| / |b|; None when neither side has the value, 1.0 (a 100 % difference) when only
    one side has it (e.g. two-point contact found by one solver only)."""
    ha = a is not None and bool(np.isfinite(a))
    hb = b is not None and bool(np.isfinite(b))
    if not (ha or hb):
        return None
    if ha != hb:
        return 1.0
    return float(abs(a - b) / max(abs(b), 1e-12))


def _num(x) -> float | None:
    """x as a float, None when it is not finite (a blocked case has no closed-form peak):
    ``verify --json`` is strict JSON, where NaN is not a value."""
    x = float(x)
    return x if np.isfinite(x) else None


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
    if l2pc >= depth and l2pe is not None and l2pe >= depth:
        l2pc, l2pe = np.nan, None  # neither two-point contact ends in the hole: nothing to compare
    # both blocked on the top surface: the closed forms have no peak (the force rises to the
    # machine's), the exact run stops at its first touch (1e-4 N): no peak to compare, not a
    # 100 % difference
    both_blocked = closed[-1:] == ["blocked"] and ex[-1:] == ["blocked"]
    rel = (lambda a, b: None) if both_blocked else _rel
    return {
        "eps0_mm": float(res.eps0[i]), "theta0_rad": float(res.theta0[i]),
        "mu": float(res.frame.mu[i]),
        "clearance_ratio": float(res.frame.c[i]),  # [4]
        "same_sequence": closed == ex,
        "sequence": " > ".join(closed) + " | " + " > ".join(ex),
        "l2_rel": _rel(None if np.isnan(l2c) else float(l2c), exact.l2),
        "l2p_rel": _rel(None if np.isnan(l2pc) else float(l2pc), l2pe),
        "peak_Fz_closed_N": _num(res.peak_insertion_force[i]),
        "peak_Fz_exact_N": _num(exact.peak_insertion_force),
        "peak_Fz_rel": rel(float(res.peak_insertion_force[i]), exact.peak_insertion_force),
        "peak_f_closed_N": _num(res.peak_contact_force[i]),
        "peak_f_exact_N": _num(exact.peak_contact_force),
        "peak_f_rel": rel(float(res.peak_contact_force[i]), exact.peak_contact_force),
    }


def floor_note(w, r, R, eps0, theta0, closed_crossed, exact_crossed) -> str | None:
    """Why the exact solver cannot judge this case, or None: the chamfer it models is at least
    5 edge radii wide (exact.modelled_chamfer_width, 5e-5 mm), and a peg whose near corner
    lands beyond the spec's narrower chamfer (eps0' > w: not crossed, Whitney [51]) but within
    that floor crosses a chamfer the part does not have.  Only where that happened: the closed
    forms say not crossed and the exact run crossed (a review saw the note on rows both called
    blocked, the corner landing 6e-5 mm out, past the floor itself).  The corner's landing point
    at the rest pose is |eps0| + r cos(theta0) - R beyond the lip (eps0' at theta0 = 0); two
    edge radii of margin cover the rounded chamfer top."""
    from .exact import EDGE_RADIUS, modelled_chamfer_width

    wm = modelled_chamfer_width(w)
    if wm <= w or closed_crossed or not exact_crossed:
        return None  # the spec's own chamfer is modelled, or the two agree on the crossing
    land = abs(eps0) + r * np.cos(theta0) - R
    if not (w < land <= wm + 2 * EDGE_RADIUS):
        return None
    return (f"outside the exact solver's validity: it models the chamfer {wm:g} mm wide (its "
            f"least, 5 edge radii; the spec's is {w:g} mm) and the peg corner lands "
            f"{land:.3g} mm beyond the hole's lip, on that floor, so the exact peg crosses a "
            f"chamfer the part does not have; the closed forms' blocked (eps0' > w, [51]) stands")


def verify_spec(spec: Spec, ev=None) -> list[dict]:
    """Run the closed forms and the exact solver on the spec's cases; one row of differences
    each, with ``exact_note`` (None, or :func:`floor_note`'s reason when the case lies outside
    the exact solver's validity).  ev: the spec's :func:`evaluate_spec` if already computed."""
    from .exact import simulate_exact

    ev = evaluate_spec(spec) if ev is None else ev
    res, s = ev.cases, ev.support
    rows = []
    for i in range(len(res)):
        ex = simulate_exact(r=float(res.frame.r[i]), R=float(res.frame.R[i]),
                            chamfer_width=spec.chamfer_width, chamfer_angle=spec.chamfer_angle,
                            depth=spec.depth, mu=float(res.frame.mu[i]), Kx=s.Kx, Kt=s.Kt, Lg=s.Lg,
                            eps0=float(res.eps0[i]), theta0=float(res.theta0[i]))
        note = floor_note(spec.chamfer_width, float(res.frame.r[i]), float(res.frame.R[i]),
                          float(res.eps0[i]), float(res.theta0[i]),
                          bool(res.chamfer_crossed[i]), bool(ex.chamfer_crossed))
        rows.append({**compare_case(res, i, ex), "exact_note": note})
    return rows


# support-travel step of the report's exact check (mm): the peaks are refined between steps,
# so 0.2 mm gives the peaks of the default 0.05 mm to 1e-14 on the designs in problems/, in
# half the time
EXACT_CHECK_STEP = 0.2


def exact_check(problem, support: dict, scenario: dict) -> dict:
    """One scenario of a design (the certified worst case) with the closed forms and with the
    exact-geometry solver: peak forces of both and their relative differences (the closed
    forms are small-angle; the difference is of order theta/mu, README "Model").  The payload
    sag shifts the rest pose of both, as in RobustProblem.evaluate."""
    from .design.problem import Scenarios
    from .exact import simulate_exact

    w = scenario
    res = problem.evaluate(support, Scenarios.single(w))
    de, dt = problem.sag(support["Kx"], support["Kt"], support["Lg"])
    ex = simulate_exact(r=w["r"], R=w["R"], chamfer_width=problem.w, chamfer_angle=problem.alpha,
                        depth=problem.depth, mu=w["mu"], Kx=support["Kx"], Kt=support["Kt"],
                        Lg=support["Lg"], eps0=w["eps0"] + de, theta0=w["theta0"] + dt,
                        max_step=EXACT_CHECK_STEP)
    row = compare_case(res, 0, ex)
    return {"same_sequence": row["same_sequence"], "sequence": row["sequence"],
            "stop_reason": ex.stop_reason,
            "peak_contact_force_closed_N": row["peak_f_closed_N"],
            "peak_contact_force_exact_N": row["peak_f_exact_N"],
            "peak_contact_force_rel": row["peak_f_rel"],
            "peak_insertion_force_closed_N": row["peak_Fz_closed_N"],
            "peak_insertion_force_exact_N": row["peak_Fz_exact_N"],
            "peak_insertion_force_rel": row["peak_Fz_rel"]}


# relative difference of a peak force, closed forms against exact geometry, above which a design
# is flagged (the closed forms' error is of order theta/mu; on the problems/ designs it stays
# under 0.1 %, over 120 random specs (benchmarks/fuzz_design.py) the median is 3e-4)
EXACT_WARN_REL = 0.05


def exact_disagreement(xc: dict) -> str | None:
    """What is wrong where the exact geometry disagrees with the closed forms at a design's
    worst case (``xc`` from :func:`exact_check`), or None: the exact solver stops (blocked,
    wedged) or a peak force differs by more than EXACT_WARN_REL.  Sequences that differ with
    agreeing peaks (e.g. a short line contact at the end of the hole) are not flagged."""
    if xc["stop_reason"] != "depth":
        return (f"the exact geometry disagrees (it stops: {xc['stop_reason']}), so the closed "
                f"forms are outside their small-angle range at this case; treat the closed forms' "
                f"value with care and check the support with `verify`")
    big = [(k, xc[f"peak_{key}_force_rel"], xc[f"peak_{key}_force_closed_N"],
            xc[f"peak_{key}_force_exact_N"])
           for k, key in (("contact force", "contact"), ("insertion force", "insertion"))]
    big = [b for b in big if b[1] is not None and b[1] > EXACT_WARN_REL]
    if not big:
        return None
    what = " and ".join(f"the peak {k} by {100 * v:.3g} % ({_n(c)} N closed, {_n(e)} N exact"
                        f"{_times(c, e)})" for k, v, c, e in big)
    return (f"the closed forms and the exact geometry differ in {what} (more than "
            f"{100 * EXACT_WARN_REL:g} %): the tilt is large against the friction or the "
            f"clearance, at the edge of the small-angle range; treat the closed forms' value "
            f"with care and check the support with `verify`")


def exact_record(problem, support: dict, scenario: dict) -> dict:
    """:func:`exact_check` of a design's worst case with its ``warning`` (None if it agrees):
    the ``exact_check`` field of design.json, which the design report prints."""
    xc = exact_check(problem, support, scenario)
    warning = exact_disagreement(xc)
    fz = xc["peak_insertion_force_exact_N"]
    if warning and fz is not None and fz > problem.max_insertion_force:
        warning += (f"; by the exact geometry this case needs more than the machine's "
                    f"{_n(problem.max_insertion_force)} N (a wedge the closed forms do not see)")
    return {**xc, "warning": warning}


def _n(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def _times(closed, exact) -> str:
    """', 2e+06 times the closed value' where the exact force is at least twice the closed one:
    the relative difference (divided by the exact value) saturates at 100 % there."""
    if closed is None or exact is None or closed <= 0 or exact < 2 * closed:
        return ""
    return f", {exact / closed:.2g} times the closed value"

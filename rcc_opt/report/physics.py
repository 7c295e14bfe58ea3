"""What a report reads off the result objects: per-case constants, the box map, the reference
supports and the worst cases to draw.  No formula of the model is re-implemented here: the
derived quantities come from :class:`~rcc_opt.model.configurations.Frame` and the named
functions of :mod:`rcc_opt.model.insertion`; forces come from the CaseResults.
"""
from __future__ import annotations

import numpy as np

from ..model import configurations as cf
from ..model import insertion as ins
from ..model.cases import CaseResults

DRAPER_4B = {"Kx": 7.0, "Kt": 53000.0}  # Draper Lab Model 4B RCC, Whitney (1982) sec. 6


def frame_of(res: CaseResults, i: int) -> cf.Frame:
    """The (mirror-normalised) frame of case i as scalars."""
    p = res.frame
    return cf.Frame(**{k: float(getattr(p, k)[i]) for k in
                       ("r", "R", "w", "alpha", "mu", "Kx", "Kt", "Lg", "e", "th0")})


def case_constants(res: CaseResults, i: int) -> dict:
    """Geometry and limits of case i (mm, rad): c [4], cD [14], theta_m [15], theta_w [50],
    l_w = mu d [49], s [54]."""
    p = frame_of(res, i)
    return {"r": p.r, "R": p.R, "d": p.d, "mu": p.mu, "c": p.c, "cR": p.cR, "cD": p.cD,
            "theta_m": float(ins.wobble_limit(p.c)), "theta_w": float(ins.wedging_angle(p.c, p.mu)),
            "l_w": p.mu * p.d, "s": float(ins.wedge_slope(p)), "w": p.w}


def first_two_point(res: CaseResults, i: int) -> str | None:
    """Name of the first two-point configuration of case i, or None."""
    for name in res.configurations(i):
        if name in ("two_point", "two_point_reverse"):
            return name
    return None


def box_position(value: float, lo: float, hi: float) -> str:
    """Where ``value`` lies in [lo, hi], in words."""
    if hi == lo:
        return "fixed"
    tol = 1e-9 * max(abs(lo), abs(hi), 1e-12)
    if abs(value - lo) <= tol:
        return "lower bound"
    if abs(value - hi) <= tol:
        return "upper bound"
    return f"interior, {100 * (value - lo) / (hi - lo):.0f} % of the way from the lower bound"


def box_map(problem, support: dict, grid_res: CaseResults, n: int, worst=None,
            worst_label: str = "certified worst case") -> dict:
    """The (eps0, theta0) map of the peak contact force over the n x n grid of
    ``problem.grid_scenarios(n)`` (largest over the friction and clearance extremes; not crossed
    -> nan), with the design's wedging and chamfer limits at the tightest corner (smallest c,
    largest mu); worst_label: the legend of the worst case's star (rcc_opt.design.record's
    worst_case_name)."""
    e = np.linspace(*problem.lateral, n)
    t = np.linspace(*problem.angular, n)
    F = np.asarray(grid_res.peak_contact_force, float).reshape(n, n, -1)
    with np.errstate(invalid="ignore"), __import__("warnings").catch_warnings():
        __import__("warnings").simplefilter("ignore", RuntimeWarning)
        Fm = np.nanmax(F, axis=2)
    # the tightest wedging corner: smallest clearance ratio, largest friction
    c_all = (grid_res.frame.R - grid_res.frame.r) / grid_res.frame.R
    j = int(np.argmax(grid_res.frame.mu / c_all))
    q = case_constants(grid_res, j)
    de, dt = problem.sag(support["Kx"], support["Kt"], support["Lg"])
    wpt = None if worst is None else (worst.scenario["eps0"], worst.scenario["theta0"])
    lim = q["w"] + q["cR"]
    return {"eps0": e, "theta0": t, "peak_contact_force": Fm, "theta_w": q["theta_w"],
            "s": q["s"], "c": q["c"], "mu": q["mu"], "sag": (float(de), float(dt)),
            "chamfer_limit": (-lim - de, lim - de), "worst": wpt,
            "worst_label": worst_label}


def grid_summary(problem, support: dict, res: CaseResults) -> dict:
    """Worst objective, worst insertion force and violated constraints of a support over a
    grid evaluation ``res`` (from ``problem.evaluate(support, problem.grid_scenarios(n))``)."""
    from ..design.worst import violated

    obj = problem.objective_values(res)
    margins = {k: (float(np.min(v)), int(np.argmin(v)))
               for k, v in problem.margins(res, support).items()}
    with np.errstate(invalid="ignore"):
        worst = float(np.nanmax(obj)) if np.isfinite(obj).any() else float("nan")
        fz = (float(np.nanmax(res.peak_insertion_force))
              if np.isfinite(res.peak_insertion_force).any() else float("nan"))
    return {"worst_objective": worst, "worst_insertion_force": fz,
            "violated": sorted(violated(margins)), "not_crossed": int(np.sum(~res.chamfer_crossed))}


def reference_supports(result) -> list[tuple[str, dict | None, str]]:
    """(name, support or None, note) of the supports the design is compared with, the design
    itself first."""
    from ..design.record import support_word
    from ..design.screen import midpoint

    pb = result.problem
    x = result.support
    word = support_word(result.certified, not pb.spec.design_variables)
    out = [("chosen (certified design)" if result.certified else f"{word} (not certified)",
            dict(x), "")]
    seed = result.seed.get("support_internal")
    out.append(("GP seed", dict(seed) if seed else None,
                "" if seed else f"seed not available ({result.seed.get('status')})"))
    out.append(("bound midpoint", {k: float(v) for k, v in midpoint(pb).items()},
                "geometric midpoint of the stiffness bounds, arithmetic of L_g"))
    out.append(("no RCC (L_g at its maximum)", {**x, "Lg": pb.bounds["Lg"][1]},
                f"K_x, K_theta as {word}"))
    fits = all(pb.bounds[k][0] <= v <= pb.bounds[k][1] for k, v in DRAPER_4B.items())
    out.append(("Draper 4B", {**DRAPER_4B, "Lg": x["Lg"]} if fits else None,
                f"K_x = 7 N/mm, K_theta = 53000 N mm/rad, L_g as {word}" if fits else
                "K_x = 7 N/mm, K_theta = 53000 N mm/rad lie outside the bounds; not evaluated"))
    return out


def worst_scenarios(problem, result, grid, grid_res: CaseResults, max_cases: int = 2):
    """Scenarios to draw: the certified worst case, the worst grid point of the other sign
    family (aligned eps0 theta0 >= 0 / opposed), and the worst at the other friction extreme.
    Returns (Scenarios, labels)."""
    from ..design.problem import Scenarios

    w = result.worst.scenario
    picks = [Scenarios(*(np.array([w[k]], float) for k in ("eps0", "theta0", "mu", "r", "R")))]
    def label(tag, e, t, m):
        return f"{tag}\neps0 = {e:.3g} mm, theta0 = {np.degrees(t):.3g} deg, mu = {m:.3g}"

    labels = [label("A: certified worst" if result.certified else "A: worst (not certified)",
                    w["eps0"], w["theta0"], w["mu"])]
    obj = np.where(np.isfinite(problem.objective_values(grid_res)),
                   problem.objective_values(grid_res), -np.inf)
    aligned = grid.eps0 * grid.theta0 >= 0
    w_aligned = w["eps0"] * w["theta0"] >= 0
    mus = sorted(set(problem.mu))
    cands = [(~aligned if w_aligned else aligned,
              "opposed" if w_aligned else "aligned")]
    if len(mus) > 1:  # the certified worst case's family at the other friction extreme
        other = mus[0] if w["mu"] == mus[-1] else mus[-1]
        cands.append((np.isclose(grid.mu, other) & (aligned if w_aligned else ~aligned),
                      f"{'aligned' if w_aligned else 'opposed'}, mu = {other:.3g}"))
    for mask, what in cands:
        if len(picks) >= max_cases or not mask.any():
            continue
        v = np.where(mask, obj, -np.inf)
        j = int(np.argmax(v))
        if not np.isfinite(v[j]):
            continue
        picks.append(grid.take([j]))
        labels.append(label(f"{'ABC'[len(labels)]}: worst {what}", grid.eps0[j], grid.theta0[j],
                            grid.mu[j]))
    return Scenarios.concat(*picks), labels


def two_point_numbers(res: CaseResults, i: int) -> dict | None:
    """The numbers of the two-point onset and l* of case i, for the equations section:
    kind ("two_point": [22], [23] from one-point lip contact; "two_point_reverse": onset
    cD/|theta1| from tip contact), the coefficients, the frame in which [82] applies, and the
    values of l2, l* from the CaseResults."""
    kind = first_two_point(res, i)
    if kind is None:
        return None
    p = frame_of(res, i)
    q = p if kind == "two_point" else p.mirrored()
    out = {"kind": kind, "l2": float(res.l2[i]), "l2p": float(res.l2p[i]),
           "lstar": float(res.lstar[i]), "frame": q, "theta1": float(cf.tip_tilt(p))}
    a, b, g = cf.two_point_quadratic(p)
    out.update(a=float(a), b=float(b), g=float(g))
    out.update(Dd=float(q.Dd), E=float(q.Kx * q.Lg * q.eps0pp), F=float(-q.Kx * q.Lg),
               lstar_raw=float(ins.lstar_eq82(q)))
    return out

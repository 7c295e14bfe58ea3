"""Monte Carlo insertion yield: errors, friction and clearance drawn at random, one vectorised
evaluation of every sample, the fraction that succeeds with a Wilson 95 % interval.

Sampling (base units mm, rad), from ``[errors.distribution]`` (``spec.distribution``):

* ``kind = "normal"``: eps0 ~ N(box centre, lateral_sigma), theta0 ~ N(box centre,
  angular_sigma), not truncated (errors beyond the box are what a yield measures);
* ``kind = "uniform"`` (also when the spec has no distribution, with a note): eps0, theta0
  uniform over the [errors] box;
* friction: N(centre of contact.friction, friction_sigma) clipped at 0 when friction_sigma is
  given, else uniform over the contact.friction interval (constant when fixed);
* clearance: when clearance_sigma is given the diametral clearance D - d ~ N(mean hole - mean
  peg, clearance_sigma) around the mean peg diameter (a draw <= 0 is a failure, with a note); else the peg
  and the hole diameters uniform over their tolerance bands, independently.

``inside_box`` counts the samples in the region the support is certified on (see
:func:`clearance_rule` for the clearance when clearance_sigma draws it around a fixed hole).

The support is the spec's when it is fixed, else the robust design of the spec (a certified one:
optimal, or certified but not proven optimal; see estimate_yield).  Success is
``CaseResults.success()``: chamfer crossed, no wedging, no jamming (and model valid).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..spec import SpecError

Z95 = 1.959963984540054
PERCENTILES = (1, 5, 25, 50, 75, 95, 99, 99.9)


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n."""
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


def sample(spec, n: int, seed: int = 0):
    """(Scenarios of n samples, description dict, notes)."""
    from ..design.problem import Scenarios

    rng = np.random.default_rng(seed)
    d = spec.distribution
    notes = []
    if d is None:
        d = {"kind": "uniform"}
        notes.append("the spec has no [errors.distribution]: errors uniform over the [errors] box")
    le, ae = spec.lateral_error, spec.angular_error
    desc = {}
    if d["kind"] == "normal":
        eps0 = rng.normal(le.mid, d["lateral_sigma"], n)
        theta0 = rng.normal(ae.mid, d["angular_sigma"], n)
        desc["eps0"] = f"normal, mean {le.mid:.6g} mm, sigma {d['lateral_sigma']:.6g} mm"
        desc["theta0"] = (f"normal, mean {math.degrees(ae.mid):.6g} deg, sigma "
                          f"{math.degrees(d['angular_sigma']):.6g} deg")
    else:
        eps0 = rng.uniform(le.lo, le.hi, n)
        theta0 = rng.uniform(ae.lo, ae.hi, n)
        desc["eps0"] = f"uniform on [{le.lo:.6g}, {le.hi:.6g}] mm"
        desc["theta0"] = f"uniform on [{math.degrees(ae.lo):.6g}, {math.degrees(ae.hi):.6g}] deg"
    fr = spec.friction
    fs = d.get("friction_sigma")
    if fs is not None:
        mu = np.clip(rng.normal(fr.mid, fs, n), 0.0, None)
        desc["mu"] = f"normal, mean {fr.mid:.6g}, sigma {fs:.6g}, clipped at 0"
    else:
        mu = rng.uniform(fr.lo, fr.hi, n)
        desc["mu"] = (f"uniform on [{fr.lo:.6g}, {fr.hi:.6g}]" if not fr.fixed else f"{fr.lo:.6g}")
    cs = d.get("clearance_sigma")
    pd_, hd = spec.peg_diameter, spec.hole_diameter
    if cs is not None:
        peg = np.full(n, pd_.mid)
        cd_mean = hd.mid - pd_.mid
        # not clipped: a draw of no clearance (interference) is a failure, as in the uniform
        # branch (it was clipped to 1e-6 of the diameter and inserted at up to 2356 N)
        hole = peg + rng.normal(cd_mean, cs, n)
        desc["clearance"] = (f"diametral clearance normal, mean {cd_mean:.6g} mm, sigma "
                             f"{cs:.6g} mm (peg {pd_.mid:.6g} mm)")
    else:
        peg = rng.uniform(pd_.lo, pd_.hi, n)
        hole = rng.uniform(hd.lo, hd.hi, n)
        def band(iv):
            return f"{iv.lo:.6g} mm (fixed)" if iv.fixed else f"uniform on [{iv.lo:.6g}, {iv.hi:.6g}] mm"

        desc["clearance"] = f"peg diameter {band(pd_)}, hole diameter {band(hd)}"
    bad = hole <= peg
    if bad.any():
        notes.append(f"{int(bad.sum())} samples had no clearance (hole <= peg) and count as "
                     f"failures")
    sc = Scenarios(eps0=eps0, theta0=theta0, mu=mu, r=peg / 2, R=hole / 2)
    return sc, {"kind": d["kind"], "description": desc}, notes


@dataclass
class YieldResult:
    doc: dict  # the yield.json document
    figure: object  # matplotlib Figure (histogram) or None
    support: dict


def yield_line(doc: dict) -> str:
    """The yield of a yield.json document ``doc`` in one line (printed by `yield` and `report`)."""
    y = doc["yield"]
    return (f"yield {y['fraction']:.6g} ({y['successes']} of {doc['samples']}), "
            f"95% Wilson interval [{y['ci95'][0]:.6g}, {y['ci95'][1]:.6g}]")


def estimate_yield(spec, *, samples: int = 100000, seed: int = 0, support: dict | None = None,
                   n_grid: int = 41, figure: bool = True, designed=None,
                   support_file: tuple | None = None) -> YieldResult:
    """The insertion yield of ``spec`` (see the module docstring); ``support`` overrides.

    designed: a DesignResult of this spec already computed (``report`` passes its own), used
    instead of designing again.  support_file: (path, design.json document, notes) where
    ``support`` is that file's (`yield --support`): the source names it, the notes go into the
    document, and its design counts as this spec's certified one only when it is of this very
    spec (same sha256) and optimal."""
    from ..design.problem import build_problem

    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SpecError("--samples", samples, "must be a positive integer", "e.g. --samples 100000",
                        show_value=True)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        # numpy's generators take non-negative integers only (a negative one raised a bare
        # numpy ValueError from the CLI)
        raise SpecError("--seed", seed, "must be a non-negative integer", "e.g. --seed 0",
                        show_value=True)
    problem = build_problem(spec)
    source = "given"
    design_info = None
    file_notes: list = []
    if support_file is not None:
        path, fdoc, file_notes = support_file
        source = f"of {path}"
        if fdoc.get("spec_sha256") == spec.sha256 and fdoc.get("status") == "optimal":
            design_info = {"status": fdoc["status"], "objective": (fdoc.get("objective") or {})
                           .get("value"), "message": fdoc.get("message")}
    if support is None:
        if spec.design_variables:
            from ..design.solve import design

            r = designed if designed is not None else design(spec, n_grid=n_grid)
            # a certified support is sampled: the optimal design, or a "failed" one whose
            # certification passed but whose exchange loop did not converge (certified, not
            # proven optimal: the source and the design record say so).  A failed design that
            # violates the box is no support to rate
            if not r.certified:
                raise DesignUnavailable(r.status, r.message)
            support = r.support
            source = ("the robust design of the spec" if r.status == "optimal" else
                      "the certified design of the spec, not proven optimal")
            design_info = {"status": r.status, "objective": r.objective, "message": r.message}
        else:
            support = {"Kx": spec.lateral_stiffness.lo, "Kt": spec.angular_stiffness.lo,
                       "Lg": spec.compliance_center.lo}
            source = "the spec's"
    support = {k: float(support[k]) for k in ("Kx", "Kt", "Lg")}
    sc, dist, notes = sample(spec, samples, seed)
    notes = [*file_notes, *notes]
    valid = sc.R > sc.r
    res = problem.evaluate(support, sc)
    ok = res.success() & valid
    k = int(ok.sum())
    lo, hi = wilson(k, samples)
    crossed = res.chamfer_crossed & valid
    f = res.peak_contact_force[crossed]
    f = f[np.isfinite(f)]
    pct = {}
    for p in PERCENTILES:
        pct[f"p{p:g}"] = float(np.percentile(f, p)) if f.size else None
    pct["max"] = float(f.max()) if f.size else None
    pct["mean"] = float(f.mean()) if f.size else None
    pct["n"] = int(f.size)
    # the samples inside the [errors] box and the spec's friction and diameter ranges: the
    # region the design is certified on.  Normal draws are not truncated, so samples outside it
    # may exceed the certified worst case; inside it they should not (a check on the certificate)
    inside = _inside_box(spec, sc)
    f_in = res.peak_contact_force[crossed & inside]
    f_in = f_in[np.isfinite(f_in)]
    rule = clearance_rule(spec)
    box = {"fraction": float(np.mean(inside)),
           "peak_contact_force_max_N": float(f_in.max()) if f_in.size else None,
           "n_crossed": int(f_in.size), "clearance_rule": rule, "clearance_check": None}
    if rule == AT_LEAST_NOMINAL:
        box["clearance_check"] = _clearance_check(spec, problem, support, sc, res, inside, crossed)
        notes.append(clearance_note(box["clearance_check"], certified=design_info is not None,
                                    peg_fixed=spec.peg_diameter.fixed))
    if (spec.distribution or {}).get("friction_sigma") is not None and spec.friction.fixed:
        # friction has no side that is safe to count as inside: the peak contact force is not
        # monotone in it (design_paper's worst case, eps0 = -1.4 mm: 2.134 N at mu = 0.02,
        # 2.058 N at 0.1, 2.690 N at 0.3), so no sample is in the certified region
        notes.append(FRICTION_NOTE.format(mu=spec.friction.lo))
    if f.size:
        counts, edges = np.histogram(f, bins=50)
    else:
        counts, edges = np.zeros(0, int), np.zeros(1)
    doc = {
        "spec": spec.name, "spec_sha256": spec.sha256, "samples": samples, "seed": seed,
        "support_source": source,
        "support": {"Kx_N_per_mm": support["Kx"], "Ktheta_Nmm_per_rad": support["Kt"],
                    "Lg_mm": support["Lg"]},
        "design": design_info,
        "distribution": dist,
        "yield": {"fraction": k / samples, "successes": k, "ci95": [lo, hi], "method": "Wilson"},
        # a draw of no clearance (hole <= peg) is a failure of its own, not a chamfer missed
        "failures": {"chamfer_not_crossed": float(np.mean(valid & ~res.chamfer_crossed)),
                     "wedging": float(np.mean(crossed & res.wedging)),
                     "jamming": float(np.mean(crossed & res.jamming)),
                     "model_invalid": float(np.mean(crossed & ~res.model_valid)),
                     "no_clearance": float(np.mean(~valid))},
        "peak_contact_force_N": pct,
        "inside_box": box,
        "histogram": {"edges_N": edges.tolist(), "counts": counts.astype(int).tolist()},
        "notes": [*spec.notes, *notes],  # what parsing the spec assumed, then the yield's
    }
    fig = None
    if figure and f.size:
        from .report import histogram_figure

        certified = ((design_info or {}).get("objective")
                     if spec.objective == "peak_contact_force" else None)
        fig = histogram_figure(f, edges, counts, pct, certified=certified,
                               inside_max=box["peak_contact_force_max_N"])
    return YieldResult(doc=doc, figure=fig, support=support)


# inside_box.clearance_rule: "bands" (each diameter within its own tolerance band) or, when
# clearance_sigma draws the hole around a fixed hole diameter, AT_LEAST_NOMINAL (see below)
BANDS, AT_LEAST_NOMINAL = "bands", "at_least_nominal"


def clearance_rule(spec) -> str:
    """How ``inside_box`` judges the clearance of a sample.

    "bands": the peg and the hole diameters each within their tolerance bands.
    "at_least_nominal": clearance_sigma is given and the hole diameter is a fixed value.  The
    support is certified at that hole only, and the hole is drawn continuously around it, so no
    sample has exactly that diameter (the "bands" test called 0 % of the samples inside).  A
    sample counts as inside with its eps0, theta0 and friction in their ranges, the peg (at its
    mean) in its band, and a hole at least the fixed diameter: at least the certified clearance.
    That rests on the model's peak contact force not growing with the clearance, the peg
    unchanged, which :func:`_clearance_check` verifies on every such sample.
    """
    d = spec.distribution or {}
    return AT_LEAST_NOMINAL if (d.get("clearance_sigma") is not None
                                and spec.hole_diameter.fixed) else BANDS


# the note for friction_sigma around a fixed friction (estimate_yield)
FRICTION_NOTE = ("the friction is a fixed {mu:g} while friction_sigma draws it around that value: "
                 "no sample has the friction the support is certified or meant for, so none is "
                 "inside the box and the check against the certified worst case has no samples "
                 "(the peak contact force is not monotone in friction, so neither side of {mu:g} "
                 "can count as covered); to have it, give contact.friction as a range "
                 "{{min, max}} the draws mostly fall in")


def _within(x, iv, f=1.0):
    lo, hi = iv.lo * f, iv.hi * f
    tol = 1e-12 * max(abs(lo), abs(hi), 1.0)
    return (x >= lo - tol) & (x <= hi + tol)


def _in_ranges(spec, sc) -> np.ndarray:
    """Samples whose eps0, theta0, friction and peg radius lie in the spec's ranges (a relative
    1e-12 of slack for the fixed values, drawn as the value itself)."""
    return (_within(sc.eps0, spec.lateral_error) & _within(sc.theta0, spec.angular_error)
            & _within(sc.mu, spec.friction) & _within(sc.r, spec.peg_diameter, 0.5))


def _inside_box(spec, sc) -> np.ndarray:
    """Samples in :func:`_in_ranges` whose hole radius lies in its band too; with the
    "at_least_nominal" clearance rule the hole radius at least the fixed one instead."""
    hole = (_within(sc.R, spec.hole_diameter, 0.5) if clearance_rule(spec) == BANDS
            else _at_least_nominal(spec, sc))
    return _in_ranges(spec, sc) & hole


def _at_least_nominal(spec, sc) -> np.ndarray:
    R0 = spec.hole_diameter.lo / 2
    return sc.R >= R0 - 1e-12 * max(R0, 1.0)


def _clearance_check(spec, problem, support, sc, res, inside, crossed) -> dict:
    """The "at_least_nominal" rule's evidence: every inside sample with more than the nominal
    clearance that crosses the chamfer is evaluated again with the hole at its fixed diameter
    (the same errors, friction and peg: a point of the certified region), and its peak contact
    force compared with that one.  n_raised counts the samples whose peak exceeds it (by more
    than a relative 1e-9), max_raise_N the largest excess (<= 0: none)."""
    from ..design.problem import Scenarios

    R0 = spec.hole_diameter.lo / 2
    more = inside & (sc.R > R0 + 1e-12 * max(R0, 1.0)) & crossed
    idx = np.flatnonzero(more)
    n_compared, n_raised, max_raise = 0, 0, None
    if idx.size:
        at = sc.take(idx)
        nom = problem.evaluate(support, Scenarios(eps0=at.eps0, theta0=at.theta0, mu=at.mu, r=at.r,
                                                  R=np.full(idx.size, R0)))
        f, f0 = res.peak_contact_force[idx], nom.peak_contact_force
        both = nom.chamfer_crossed & np.isfinite(f) & np.isfinite(f0)
        excess = f[both] - f0[both]
        n_compared = int(both.sum())
        n_raised = int(np.sum(excess > 1e-9 * np.maximum(np.abs(f0[both]), 1.0)))
        max_raise = float(excess.max()) if excess.size else None
    return {"nominal_clearance_mm": float(spec.hole_diameter.lo - spec.peg_diameter.mid),
            "hole_diameter_mm": float(spec.hole_diameter.lo),
            "fraction_less_clearance": float(np.mean(_in_ranges(spec, sc) & ~_at_least_nominal(spec, sc))),
            "n_compared": n_compared, "n_raised": n_raised, "max_raise_N": max_raise}


def clearance_note(chk: dict, certified: bool, peg_fixed: bool = True) -> str:
    """The note that explains the "at_least_nominal" rule (console, yield.json, report)."""
    what = "the design is certified at" if certified else "the spec's support is meant for"
    c = f"{chk['nominal_clearance_mm']:.6g} mm"
    where = (f"the nominal diametral clearance {c} only" if peg_fixed else
             f"that hole only (the nominal diametral clearance {c} with the peg at its mean)")
    text = (f"the hole diameter is a fixed {chk['hole_diameter_mm']:.6g} mm, so {what} {where}, "
            f"while clearance_sigma draws the clearance around it: the samples inside the box are "
            f"those with the errors and friction in their ranges and at least the nominal "
            f"clearance; the {100 * chk['fraction_less_clearance']:.4g} % with the errors and "
            f"friction in range but less clearance are outside (a tighter fit, which the "
            f"certificate does not cover). In the model more clearance, the peg unchanged, does "
            f"not raise the peak contact force: the chamfer crossing is shorter (eps0' tan(alpha)), "
            f"with the same force at each depth of it; in one-point and line contact the support's deflection grows with "
            f"eps0' = eps0 - cR, which falls; in two-point contact the lip force at a given "
            f"depth does not grow where the model is valid")
    n, k = chk["n_compared"], chk["n_raised"]
    if n == 0:
        return text + "; no inside sample with more clearance crossed the chamfer: nothing to check here"
    if k == 0:
        return (text + f"; checked here: each of the {n} inside samples with more clearance, "
                f"evaluated again at the nominal clearance, had a peak contact force no higher")
    return (text + f"; but checked here, {k} of the {n} inside samples with more clearance had "
            f"a higher peak contact force than at the nominal clearance (by up to "
            f"{chk['max_raise_N']:.4g} N): for them the certified bound does not follow")


class DesignUnavailable(RuntimeError):
    """The spec's support is free and its design is not certified (no support to sample)."""

    def __init__(self, status: str, message: str):
        self.status, self.message = status, message
        super().__init__(f"design {status}: {message}")

"""The content of the design and evaluate reports, as blocks of :mod:`rcc_opt.report.doc`.

The design report's numbers are read from the design.json document (``doc``, from
:func:`rcc_opt.design.record.design_record`), so the report and the JSON agree digit for digit;
what the JSON does not hold (the box map, the reference supports, the histories) is evaluated
once here through the problem (``problem.evaluate``) and the model's ``history``.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from .. import __version__
from ..design.record import status_detail, support_name, worst_case_name
from ..design.seed import LG_FLOOR_MM
from ..design.solve import cost_verb
from ..evaluate import RECORD_KEYS, clearance_varies, l2p_text, past_depth_notes
from . import figures as F
from . import physics as P
from .doc import Bullets, Drawing, Equation, Equations, Figure, Heading, Para, Table, Title
from .fmt import angle, deg, fmt, num, spec_source, words

N_GRID = 41  # the box map and the reference comparison: one 41 x 41 grid evaluation each
MAX_CASES = 4  # evaluate report: histories of at most this many (worst) cases

VAR_TEXT = {"Kx": ("lateral stiffness", "K_x", "N/mm", 1.0),
            "Kt": ("angular stiffness", "K_theta", "N mm/rad", 1000.0),
            "Lg": ("compliance-centre distance", "L_g", "mm", 1.0)}
SPEC_VAR = {"lateral_stiffness": "Kx", "angular_stiffness": "Kt", "compliance_center": "Lg"}


# ---------------------------------------------------------------------------------- helpers

def ivl(iv, unit: str, sig: int = 4, angle_: bool = False) -> str:
    f = (lambda x: deg(x, sig)) if angle_ else (lambda x: fmt(x, unit, sig))
    if iv.fixed:
        return f(iv.lo)
    if angle_:
        return f"{num(math.degrees(iv.lo), sig)} to {deg(iv.hi, sig)}"
    return f"{num(iv.lo, sig)} to {fmt(iv.hi, unit, sig)}"


def title_block(kind: str, spec) -> Title:
    lines = []
    if spec.description:
        lines.append(spec.description)
    lines.append(f"spec: {spec_source(spec)}")
    lines.append(f"spec sha256: {spec.sha256}")
    lines.append(f"rcc_opt {__version__}, model: Whitney (1982) closed forms")
    return Title(f"RCC {kind} report: {spec.name}", lines)


def spec_table(spec, objective: bool = True) -> Table:
    """The spec restated with units (``objective``: with the design objective's row)."""
    rows = [
        ["peg diameter", "d = 2r", ivl(spec.peg_diameter, "mm", 6), "peg.diameter"],
        ["hole diameter", "D = 2R", ivl(spec.hole_diameter, "mm", 6), "hole.diameter"],
        ["clearance ratio (R - r)/R [4]", "c", ivl(spec.clearance_ratio, "", 4), "derived"],
        ["chamfer width", "w", fmt(spec.chamfer_width, "mm"), "hole.chamfer_width"],
        ["chamfer angle (from horizontal)", "alpha", deg(spec.chamfer_angle), "hole.chamfer_angle"],
        ["insertion depth", "-", fmt(spec.depth, "mm"), "hole.depth"],
        ["friction coefficient", "mu", ivl(spec.friction, ""), "contact.friction"],
        ["lateral error box", "eps0", ivl(spec.lateral_error, "mm"), "errors.lateral"],
        ["angular error box", "theta0", ivl(spec.angular_error, "rad", angle_=True),
         "errors.angular"],
    ]
    if spec.cases:
        rows.append(["explicit cases (eps0, theta0)", "-",
                     "; ".join(f"({fmt(e, 'mm')}, {deg(t)})" for e, t in spec.cases),
                     "errors.case"])
    if spec.distribution is not None:
        rows.append(["error distribution", "-", spec.distribution.get("kind", "-"),
                     "errors.distribution"])
    for key, unit in (("lateral_stiffness", "N/mm"), ("angular_stiffness", "N mm/rad"),
                      ("compliance_center", "mm")):
        iv = getattr(spec, key)
        name, sym, _, _ = VAR_TEXT[SPEC_VAR[key]]
        rows.append([name + ("" if iv.fixed else " (design variable)"), sym, ivl(iv, unit),
                     f"support.{key}"])
    rows.append(["machine insertion force", "F_max", fmt(spec.max_insertion_force, "N"),
                 "machine.max_insertion_force"])
    if spec.force_direction_error is not None:
        rows.append(["force direction error", "phi", angle(spec.force_direction_error),
                     "machine.force_direction_error"])
    if objective:
        rows.append(["objective (minimise the worst case of)", "-", words(spec.objective),
                     "objective.minimize"])
    if spec.max_contact_force is not None:
        rows.append(["contact force limit", "-", fmt(spec.max_contact_force, "N"),
                     "limits.max_contact_force"])
    if spec.payload is not None:
        p = spec.payload
        rows.append(["payload mass", "m", fmt(p.mass, "kg"), "payload.mass"])
        rows.append(["payload centre of mass above the compliance centre", "a",
                     fmt(p.com_distance, "mm"), "payload.com_distance"])
        if p.orientation is not None:
            rows.append(["insertion axis to gravity", "-", deg(p.orientation), "payload.orientation"])
        else:
            rows.append(["payload lateral acceleration", "-", fmt(p.lateral_acceleration, "mm/s^2"),
                         "payload.lateral_acceleration"])
    return Table(["quantity", "symbol", "value", "TOML key"], rows, "The spec, restated in base units")


def equations(res, i: int, title: str) -> list:
    """The equations of the model with the numbers of case i substituted."""
    q = P.case_constants(res, i)
    p = P.frame_of(res, i)
    n6 = lambda x: num(x, 6)  # noqa: E731 (radii need more digits for the clearance)

    def v(x, sig=4):  # a number inside an expression: negatives in parentheses
        s = num(x, sig)
        return f"({s})" if s.startswith("-") else s

    eqs = [
        Equation("Whitney (1982) [4], clearance ratio",
                 f'c = (R - r)/R = ({n6(q["R"])} - {n6(q["r"])})/{n6(q["R"])} = {num(q["c"])}'),
        Equation("[14], diametral clearance",
                 f'c D = 2 (R - r) = {v(q["cD"])} "mm"'),
        Equation("[15], wobble limit",
                 f'theta_m = sqrt(2 c) = sqrt(2 dot {v(q["c"])}) = {num(q["theta_m"])} "rad"'),
        Equation("[50], wedging angle",
                 f'theta_w = c / mu = {v(q["c"])} / {v(q["mu"])} = {num(q["theta_w"])} "rad"'),
        Equation("[49], wedging depth",
                 f'l_w = mu d = {v(q["mu"])} dot {v(q["d"])} "mm" = {num(q["l_w"])} "mm"'),
        Equation("[54], wedging slope of the support",
                 f'''s = L_g / (L_g^2 + K_theta / K_x) = {v(p.Lg)} / ({v(p.Lg)}^2 + {v(p.Kt)} / '''
                 f'''{v(p.Kx)}) = {num(q["s"])} "1/mm"'''),
    ]
    lhs = abs(p.th0 + q["s"] * p.e)
    eqs.append(Equation(
        "[53], simplified no-wedging condition at this case",
        f'abs(theta_0 + s epsilon_0) = abs({v(p.th0)} + {v(q["s"])} dot {v(p.e)}) = {num(lhs)} "rad" '
        f'{"lt" if lhs < q["theta_w"] else "gt.eq"} theta_w = {num(q["theta_w"])} "rad"'))
    tp = P.two_point_numbers(res, i)
    blocks: list = [Heading(title, 1),
                    Para(f"The closed forms of Whitney (1982) with the numbers of {case_words(res, i)} "
                         f"substituted (mirror-normalised frame: eps0 >= 0; any payload sag "
                         f"included; N, mm, rad).")]
    if tp is not None and tp["kind"] == "two_point":
        eqs.append(Equation(
            "[22], coefficients of a l^2 - b l + g = 0",
            f'a = {v(tp["a"])} "N", quad b = {v(tp["b"])} "N mm", quad g = {v(tp["g"])} "N" "mm"^2'))
        eqs.append(Equation(
            "[23], onset of two-point contact",
            f'l_2 = (b - sqrt(b^2 - 4 a g)) / (2 a) = ({v(tp["b"])} - sqrt({v(tp["b"])}^2 - 4 dot '
            f'{v(tp["a"])} dot {v(tp["g"])})) / (2 dot {v(tp["a"])}) = {num(tp["l2"])} "mm"'))
    elif tp is not None:
        eqs.append(Equation(
            "[12], tilt at the chamfer bottom",
            f'theta_1 = {num(tp["theta1"])} "rad"'))
        eqs.append(Equation(
            "onset of reverse two-point contact (tip riding the wall meets the far lip, "
            "[14] with [12]; not derived in the paper)",
            f'l_2 = (c D) / abs(theta_1) = {v(q["cD"])} / {v(abs(tp["theta1"]))} = '
            f'{num(tp["l2"])} "mm"'))
    if tp is not None:
        f = tp["frame"]
        mirror = ", mirrored frame" if tp["kind"] != "two_point" else ""
        num_ = (4 * tp["Dd"] + 2 * f.mu * f.d * tp["F"]) * f.cD
        den_ = num_ / tp["lstar_raw"]
        eqs.append(Equation(
            "[82], depth of the two-point peak insertion force, with D = K_x L_g^2 + K_theta = "
            f"{num(tp['Dd'])} N mm/rad, E = K_x L_g eps0'' = {num(tp['E'])} N mm, "
            f"F = -K_x L_g = {num(tp['F'])} N{mirror}",
            'l^* = ((4 D + 2 mu d F) c D) / (2 D theta_0 + E (2 - mu d / L_g) + F (theta_0 mu d - c D))'))
        eqs.append(Equation(
            "[82], numerator",
            f'(4 D + 2 mu d F) c D = (4 dot {v(tp["Dd"])} + 2 dot {v(f.mu)} dot {v(f.d)} dot '
            f'{v(tp["F"])}) dot {v(f.cD)} = {num(num_)}'))
        eqs.append(Equation(
            "[82], denominator",
            f'2 dot {v(tp["Dd"])} dot {v(f.th0)} + {v(tp["E"])} (2 - {v(f.mu)} dot {v(f.d)} / {v(f.Lg)}) '
            f'+ {v(tp["F"])} ({v(f.th0)} dot {v(f.mu)} dot {v(f.d)} - {v(f.cD)}) = {num(den_)}'))
        raw = f'l^* = {v(num_)} / {v(den_)} = {num(tp["lstar_raw"])} "mm"'
        if abs(tp["lstar"] - tp["lstar_raw"]) > 1e-9 * max(1.0, abs(tp["lstar"])):
            raw += f', "clamped to" [l_2, min(l\'_2, "depth")]: l^* = {num(tp["lstar"])} "mm"'
        eqs.append(Equation("[82], value (the depth of the peak of F_z in two-point contact)", raw))
    blocks.append(Equations(eqs))
    if tp is None:
        blocks.append(Para("No two-point contact at this case: the onset l2 [23] and the peak "
                           "depth l* [82] do not arise."))
    return blocks


def case_words(res, i: int) -> str:
    return (f"the case eps0 = {fmt(res.eps0[i], 'mm')}, theta0 = {deg(res.theta0[i])}, "
            f"mu = {num(res.frame.mu[i])}, c = {num(P.case_constants(res, i)['c'])}")


def figure_blocks(res, idx, labels, what: str) -> list:
    """Histories, life cycle and jamming diagram of cases ``idx`` of ``res``: Drawings, built
    where they are drawn (the depth histories once per process, for the three of them)."""
    from ..model.cases import history

    hs = functools.cache(lambda: [history(res, i) for i in idx])

    n = len(idx)
    # weights (Drawing): 3 + axes; the jamming diagram has a colour bar per case
    return [
        Figure("fig_history", f"Insertion force F_z (with the largest normal contact force, "
                              f"dashed), lateral force F_x, moment M about the tip and tilt "
                              f"theta against depth for {what}; the background shows the contact "
                              f"configuration (Whitney 1982, Figs. 20-25).",
               # 85 % of the text width: the 4-row figure then takes under 2/3 of an A4 page
               # and fits below its heading more often (at 100 % it left most of a page blank)
               Drawing(lambda: F.history_figure(hs(), labels), 3 + 4 * n), "85%"),
        Figure("fig_lifecycle", "Life-cycle plot (Whitney 1982, Figs. 6, 8): |theta| against "
                                "depth with the two-point geometry theta = cD/l [14], the wobble "
                                "limit theta_m = sqrt(2c) [15], the wedging angle theta_w = c/mu "
                                "[50] and l_w = mu d [49]; circles mark the two-point onset l2. "
                                "Log axes: the chamfer phase (depth <= 0) is not drawn.",
               Drawing(lambda: F.lifecycle_figure(res, idx, labels, hs()), 4), "75%"),
        Figure("fig_jamming", "Jamming diagram (Whitney 1982, Fig. 11): the parallelograms "
                              "|M/(r F_z) + mu (1 + lambda) F_x/F_z| <= lambda, |F_x/F_z| <= 1/mu "
                              "[55], [56] at several depths (lambda = l/(2 r mu) [29]) and the "
                              "force ratios of each case during contact, coloured by depth.",
               Drawing(lambda: F.jamming_figure(res, idx, labels, hs()), 3 + 2 * n)),
    ]


# ---------------------------------------------------------------------------------- design

#: what a designer can do about an active geometric constraint, whose price the NLP's
#: multipliers do not give (they are per unit of a limit the spec sets; a review: "chamfer
#: crossed is active" left the value of a wider chamfer to be found by hand)
#: (the error box and the friction have their first-order prices among the sensitivities)
ACTIVE_HINT = {
    "chamfer_crossed": "a trade study sweeping hole.chamfer_width shows what a wider chamfer "
                       "is worth",
    "no_wedging": "a trade study sweeping hole.diameter shows what more clearance is worth",
    "force_direction": "a trade study sweeping machine.force_direction_error shows what a "
                       "straighter push is worth",
}


def on_bounds(doc: dict) -> str:
    """At a glance: the support values that sit on a bound of the spec (active support-bound
    constraints), which the bounds rather than the insertion decide (a review: without a payload
    every design sat on the softest stiffnesses, and the report did not say so up front)."""
    s = doc.get("support") or {}
    parts = []
    for c in doc.get("constraints", []):
        if not (c["name"].startswith("support.") and c["active"]):
            continue
        _, k, side = c["name"].split(".")
        var = SPEC_VAR[k]
        _, sym, unit, _ = VAR_TEXT[var]
        parts.append(f"{sym} = {fmt(s[RECORD_KEYS[var]], unit)} at its "
                     f"{'minimum' if side == 'min' else 'maximum'} (support.{k}.{side})")
    if not parts:
        return ""
    these = "this value" if len(parts) == 1 else "these values"
    return (f"On the bounds: {', '.join(parts[:-1]) + ' and ' if len(parts) > 1 else ''}"
            f"{parts[-1]}. The spec's bounds, not the insertion, set {these}; \"Active "
            f"constraints and sensitivities\" gives what moving a bound would change.")


def _bound_text(c: dict) -> str:
    """'raising the minimum lateral stiffness by 1 N/mm costs X N'."""
    parts = c["name"].split(".")  # support.<key>.<min|max>
    var = SPEC_VAR[parts[1]]
    name, sym, unit, step = VAR_TEXT[var]
    s = c.get("sensitivity")
    if s is None:
        return f"{words(c['name'])} is active (no sensitivity available)"
    if parts[2] == "min":
        dv, verb = s * step, "raising the minimum"
    else:
        dv, verb = -s * step, "lowering the maximum"
    return (f"{verb} {name} {sym} by {num(step)} {unit} {cost_verb(dv)} {fmt(abs(dv), 'N')} of "
            f"the objective")


def design_figures(result) -> dict | None:
    """The figures of a design report with the grid evaluations they rest on (None without a
    design): one 41 x 41 grid evaluation of the chosen support (box map, reference comparison,
    worst cases), the error-box figure and the figures of the worst cases, as Drawings (built
    when drawn; :func:`figure_drawings` lists them).  They need nothing of design.json, so the
    command line draws them while the exact check runs in a child process (rcc_opt/cli.py)."""
    if result.support is None:
        return None
    pb, x = result.problem, result.support
    grid = pb.grid_scenarios(N_GRID)
    gres = pb.evaluate(x, grid)
    box = P.box_map(pb, x, gres, N_GRID, result.worst, worst_case_name(result.certified))
    sc, labels = P.worst_scenarios(pb, result, grid, gres)
    wres = pb.evaluate(x, sc)
    name = support_name(result.certified, not pb.spec.design_variables)
    # the error box: 1 or 2 panels (zoomed) and a colour bar
    return {"grid": grid, "gres": gres, "box": box,
            "error_box": Drawing(lambda: F.error_box_figure(box), 6 if F.box_zoomed(box) else 5),
            "wres": wres,
            "cases": figure_blocks(wres, list(range(len(sc))), labels,
                                   f"the worst cases of the {name}")}


def figure_drawings(figures: dict | None) -> list:
    """Every Drawing of :func:`design_figures` (none without a design)."""
    if figures is None:
        return []
    return [figures["error_box"]] + [b.fig for b in figures["cases"]]


def design_document(result, doc: dict, figures: dict | None = None) -> list:
    """The blocks of a design report (``doc`` = design_record(result); ``figures`` =
    design_figures(result), built here if not given)."""
    pb = result.problem
    spec = pb.spec
    b: list = [title_block("design", spec)]
    status = doc["status"]
    ok = result.certified  # a failed design that violates the box is not called certified
    fixed = not spec.design_variables
    worst_name, sup_name = worst_case_name(ok), support_name(ok, fixed)
    b.append(Heading("Summary"))
    msg = status_detail(status, doc["message"].rstrip())  # without a repeat of the status
    msg = msg[:1].upper() + msg[1:]
    b.append(Para(f"Status: {status}. {msg}{'' if msg.endswith('.') else '.'}"))
    xc = doc["exact_check"]  # design_record's exact-geometry check (None without a design)
    if xc and xc["warning"]:  # at a glance: the same warning as under the worst case
        b.append(Para(f"Warning: at the {worst_name} {xc['warning']}. Details under "
                      f"\"{'Certified worst case' if ok else 'Worst case found'}\"."))
    s, o = doc["support"], doc["objective"]
    if s is not None:
        b.append(Table(["quantity", "value"], [
            ["lateral stiffness K_x", fmt(s["Kx_N_per_mm"], "N/mm")],
            ["angular stiffness K_theta", fmt(s["Ktheta_Nmm_per_rad"], "N mm/rad")],
            ["compliance-centre distance L_g (above the peg tip)", fmt(s["Lg_mm"], "mm")],
            [f"certified worst-case {words(o['name'])}" if ok else
             f"worst-case {words(o['name'])} (not certified)", fmt(o["value"], o["unit"])],
        ], "The chosen support" if ok else
            ("The given support (every value fixed in the spec)" if fixed else
             "The best support found") + ", not certified: it violates the constraints under "
            "\"Certification\""))
        bounds = on_bounds(doc)
        if bounds and ok:
            b.append(Para(bounds))
    if doc.get("notes"):
        b.append(Heading("Notes"))
        b.append(Bullets(list(doc["notes"])))
    b.append(Heading("Specification"))
    b.append(spec_table(spec))

    b.append(Heading("Constraints and margins"))
    rows = []
    reasons = any(c.get("reason") for c in doc["constraints"])
    for c in doc["constraints"]:
        rows.append([c["name"] if "." in c["name"] else words(c["name"]),
                     fmt(c["margin"], "" if c["unit"] == "-" else c["unit"]),
                     "yes" if c["active"] else "no",
                     "-" if c.get("sensitivity") is None else num(c["sensitivity"])]
                    + ([c.get("reason", "")] if reasons else []))
    b.append(Table(["constraint", "margin (>= 0 holds)", "active", "d objective / d limit (N per unit)"]
                   + (["reason"] if reasons else []), rows, f"Every constraint at the {sup_name} (smallest margin over "
                                     "the certification grid)" if s is not None else
                   "The constraints no support can meet, with the reason (no support was chosen)"))
    b.append(Heading("Active constraints and sensitivities"))
    items = []
    for c in doc["constraints"]:
        if not c["active"]:
            continue
        if c["name"].startswith("support."):
            items.append(_bound_text(c) + ".")
        else:
            extra = f" ({c['reason']})" if c.get("reason") else ""
            hint = ACTIVE_HINT.get(c["name"]) if c.get("margin") is not None else None
            items.append(f"{words(c['name'])} is active{extra}"
                         + (f"; no multiplier gives its price here: {hint}" if hint else "") + ".")
    if not items:
        items.append("no constraint is active: the optimum is interior")
    items.extend(x["text"] + "." for x in doc.get("sensitivities", []))
    b.append(Bullets(items))

    b.append(Heading("Seed versus NLP"))
    sd, sv = doc["seed"], doc["solver"]
    if sd.get("status") == "not run" and sv.get("status") == "not run":
        b.append(Para("Neither the seed nor the NLP ran: the prechecks found the spec infeasible."))
    else:
        _seed_vs_nlp(b, sd, sv, s, o, status, pb.bounds["Lg"][0], ok)
    cert = doc.get("certification")
    b.append(Heading("Certification"))
    if cert is None:
        b.append(Para("Not certified (no design)."))
    else:
        viol = cert["violations"]
        b.append(Table(["item", "value"], [
            ["grid", cert["grid"]],
            ["points evaluated", str(cert["points"])],
            [f"worst {words(o['name'])}", fmt(cert["worst_value"], "N")],
        ] + ([] if pb.objective == "peak_contact_force" else [
            ["worst peak contact force", fmt(cert["worst_peak_contact_force_N"], "N")]]) + [
            ["violated constraints", ", ".join(f"{words(x['name'])} by {num(-x['margin'])}"
                                              for x in viol) or "none"],
        ], f"Certification of the {sup_name}"))

    if result.support is None:
        return b

    # --- one 41 x 41 grid evaluation of the chosen support: box map, comparison, worst cases
    figs = design_figures(result) if figures is None else figures
    grid, gres = figs["grid"], figs["gres"]
    wc = doc["worst_case"]
    b.append(Heading("Certified worst case" if ok else "Worst case found (not certified)"))
    def within(v, lo, hi, what):
        return "fixed" if lo == hi else f"{P.box_position(v, lo, hi)} of the {what}"

    where = [f"eps0 = {fmt(wc['eps0_mm'], 'mm')} ({within(wc['eps0_mm'], *pb.lateral, 'lateral box')})",
             f"theta0 = {angle(wc['theta0_rad'])} "
             f"({within(wc['theta0_rad'], *pb.angular, 'angular box')})",
             f"mu = {num(wc['mu'])} ({within(wc['mu'], *pb.mu, 'friction range')})"]
    cs = sorted((R - r) / R for r, R in set(pb.radii))
    where.append(f"c = {num(wc['clearance_ratio'])} ("
                 + ("fixed" if len(cs) == 1 else ("smallest" if math.isclose(
                     wc['clearance_ratio'], cs[0], rel_tol=1e-9) else "largest")) + " clearance)")
    b.append(Bullets(where + [
        f"configurations: {' > '.join(words(c) for c in wc['configurations'])}",
        f"peak contact force {fmt(wc['peak_contact_force_N'], 'N')}, peak insertion force "
        f"{fmt(wc['peak_insertion_force_N'], 'N')}"]))
    fe, fc, rel = (xc[k] for k in ("peak_contact_force_exact_N", "peak_contact_force_closed_N",
                                   "peak_contact_force_rel"))
    side = ("" if fe is None or fc is None
            else f", the closed form {'lower' if fe > fc else 'higher'}")
    b.append(Para(
        f"Exact-geometry check of this case (rcc_opt/exact.py, no small-angle approximation): "
        f"peak contact force {fmt(fe, 'N')} against {fmt(fc, 'N')} from the closed forms "
        f"({num(None if rel is None else 100 * rel, 2)} %{side}), peak insertion force "
        f"{fmt(xc['peak_insertion_force_exact_N'], 'N')} against "
        f"{fmt(xc['peak_insertion_force_closed_N'], 'N')}; configuration sequences "
        f"{'agree' if xc['same_sequence'] else 'differ: ' + xc['sequence']}. The certification "
        f"uses the closed forms (Whitney's small-angle model), whose error is of order "
        f"theta/mu." + (f" Warning: here {xc['warning']}." if xc["warning"] else "")))
    box = figs["box"]
    zoomed = F.box_zoomed(box)
    b.append(Figure("fig_error_box",
                    f"The error box (black outline) in the (eps0, theta0) plane over the peak contact force "
                    f"({N_GRID} x {N_GRID} grid, worst of the friction and clearance extremes), the "
                    f"wedging limit |theta0 + s eps0| = c/mu [53], [54] (s = {fmt(box['s'], '1/mm')}, "
                    f"c = {num(box['c'])}, mu = {num(box['mu'])}), the chamfer limits "
                    f"|eps0| = w + cR [51] and the {worst_name} (star)"
                    + (f"; the limits are shifted by the payload sag (tip {fmt(box['sag'][0], 'mm')}, "
                       f"tilt {angle(box['sag'][1])})" if any(box["sag"]) else "")
                    + ("; right: the box alone, zoomed." if zoomed else "."),
                    figs["error_box"], "100%" if zoomed else "72%"))

    b.append(Heading("Reference supports on the same box"))
    rows = []
    for k, (name, sup, note) in enumerate(P.reference_supports(result)):
        if sup is None:
            rows.append([name, "-", "-", "-", "-", "-", "-", note])
            continue
        r = gres if k == 0 else pb.evaluate(sup, grid)  # the first: the design, evaluated above
        g = P.grid_summary(pb, sup, r)
        rows.append([name] + _support_cells({"Kx_N_per_mm": sup["Kx"], "Ktheta_Nmm_per_rad": sup["Kt"],
                                             "Lg_mm": sup["Lg"]})
                     + [fmt(g["worst_objective"], "N"), fmt(g["worst_insertion_force"], "N"),
                        ", ".join(words(k) for k in g["violated"]) or "none", note])
    b.append(Table(["support", "K_x", "K_theta", "L_g", f"worst {words(pb.objective)}",
                    "worst insertion force", "violated", "note"], rows,
                   f"Reference supports on the {N_GRID} x {N_GRID} grid of the box at the friction "
                   "and clearance extremes (no local polish, so "
                   + ("the chosen support's value may sit slightly below its certified "
                      if ok else f"the value of the {sup_name} may sit slightly below its worst "
                      f"case found, ") + f"{fmt(o['value'], 'N')})"))

    wres = figs["wres"]
    b.extend(equations(wres, 0, f"Equations at the {worst_name}"))
    b.append(Heading("Insertion at the worst cases"))
    b.append(Para(f"Case A is the {worst_name}; case B is the worst point of the "
                  f"{N_GRID} x {N_GRID} grid in the other sign family (aligned: eps0 theta0 >= 0, "
                  "opposed: eps0 theta0 < 0; the mirror image (eps0, theta0) -> (-eps0, -theta0) "
                  "of a case behaves the same without payload)."))
    b.extend(figs["cases"])
    return b


def _seed_vs_nlp(b, sd, sv, s, o, status, lg_min: float, ok: bool = True):
    """The seed-versus-NLP table and the gap; lg_min: the lower bound of L_g (mm); ok: the
    design is certified (DesignResult.certified)."""
    b.append(Table(["stage", "objective", "K_x", "K_theta", "L_g", "status", "iterations",
                    "time"], [
        ["GP seed (closed-form bound)", fmt(sd["objective"], "N")]
        + _support_cells(sd["support"]) + [f"GP {sd['status']}", "-", fmt(sd["time_s"], "s", 3)],
        [f"NLP (exchange loop, start: {sv.get('start') or '-'})", fmt(sv.get("nlp_objective"), "N")]
        + _support_cells(s) + [str(sv.get("status")),
                               f"{sv.get('iterations')} IPOPT, {sv.get('outer_iterations')} outer",
                               fmt(sv.get("time_s"), "s", 3)],
        ["certified (dense grid)" if ok else "dense grid (not certified)", fmt(o["value"], "N")]
        + _support_cells(s)
        + [status, "-", "-"],
    ], "The GP seed against the NLP (the NLP time is that of the whole design run; the seed's "
       "status is its GP solve's, not a certification: the GP's wedging condition is the "
       "simplified one [53], [54], so the seed support may still wedge by [49], see the "
       "reference supports)"))
    gap = sd.get("gap")
    what = "certified" if ok else "dense-grid"
    b.append(Para(f"Gap, seed minus {what} objective: {fmt(gap, 'N')}"
                  + (f" ({num(100 * gap / o['value'], 3)} % of the {what} value)"
                     if gap is not None and o["value"] else "")
                  + f"; the NLP used {sv.get('scenarios')} scenarios. Seed: {sd.get('bound') or '-'}."))
    notes = []
    if str(sd.get("status", "")).endswith("_inaccurate"):
        notes.append(f"the GP status {sd['status']} is cvxpy's word for Clarabel's AlmostSolved: "
                     "it stopped at its reduced tolerances (as it can at a seed on a corner of "
                     "the bounds). Its value is the bound evaluated at the seed's support, so it "
                     "is still an upper bound there; the seed may miss the GP's other "
                     "constraints by that tolerance. The seed is only the NLP's first start; the "
                     "design is the NLP's and is "
                     + ("certified" if ok else "checked") + " on the grid (next section)")
    sup = sd.get("support") or {}
    if (sup.get("Lg_mm") is not None and lg_min < LG_FLOOR_MM
            and abs(sup["Lg_mm"] - LG_FLOOR_MM) <= 1e-6 * LG_FLOOR_MM):
        notes.append(f"the seed's L_g = {num(LG_FLOOR_MM)} mm is the GP's floor (a GP variable "
                     f"must be positive); the L_g range below it, down to the lower bound of "
                     f"{num(lg_min)} mm, is left to the NLP")
    if notes:
        b.append(Para("Note: " + "; ".join(notes) + "."))


def _support_cells(s: dict | None) -> list[str]:
    if s is None:
        return ["-", "-", "-"]
    return [fmt(s["Kx_N_per_mm"], "N/mm"), fmt(s["Ktheta_Nmm_per_rad"], "N mm/rad"),
            fmt(s["Lg_mm"], "mm")]


# ---------------------------------------------------------------------------------- evaluate

def evaluate_document(evaluation) -> list:
    """The blocks of an evaluate report (numbers from ``evaluation.record()``)."""
    spec = evaluation.spec
    rec = evaluation.record()
    res = evaluation.cases
    b: list = [title_block("evaluation", spec)]
    notes = [*spec.notes, *evaluation.notes]  # the l2' mark's note is the table's caption
    if notes:
        b.append(Heading("Notes"))
        b.append(Bullets(notes))
    b.append(Heading("Specification"))
    b.append(spec_table(spec, objective=False))
    s = rec["support"]
    b.append(Heading("Support"))
    b.append(Table(["quantity", "value"], [
        ["lateral stiffness K_x", fmt(s["Kx_N_per_mm"], "N/mm")],
        ["angular stiffness K_theta", fmt(s["Ktheta_Nmm_per_rad"], "N mm/rad")],
        ["compliance-centre distance L_g (above the peg tip)", fmt(s["Lg_mm"], "mm")],
    ], "The support evaluated"))
    b.append(Heading("Cases"))
    b.append(Para(f"Verdict: {evaluation.verdict()} (a case fails when it does not cross the "
                  f"chamfer, wedges [49], jams or leaves the model's validity)."))
    cases = rec["cases"]
    bands = clearance_varies(cases)  # peg or hole diameter bands
    b.append(Table(["#", "eps0", "theta0", "mu", *(["c"] if bands else []), "configurations", "l2",
                    "l2'", "theta2", "l*"], [
        [str(k + 1), fmt(c["eps0_mm"], "mm"), deg(c["theta0_rad"]), num(c["mu"]),
         *([num(c["clearance_ratio"])] if bands else []),
         " > ".join(words(x) for x in c["configurations"]), fmt(c["l2_mm"], "mm"),
         l2p_text(c, spec.depth, fmt(c["l2p_mm"], "mm")), fmt(c["theta2_rad"], "rad"),
         fmt(c["lstar_mm"], "mm")]
        for k, c in enumerate(cases)], "Cases: contact sequence and two-point events "
                                       "(l2, l2' [23], [24], theta2 = cD/l2 [14], l* [82])"
                                       + "".join(f"; {n}" for n in
                                                 past_depth_notes(cases, spec.depth))))
    yn = lambda v: "yes" if v else "no"  # noqa: E731
    b.append(Table(["#", "peak F_z", "at", "peak normal force", "at", "chamfer crossed",
                    "wedging [49]", "wedging (cone)", "jamming", "wobble ok", "jamming angle",
                    "model valid"], [
        [str(k + 1), fmt(c["peak_insertion_force_N"], "N"), fmt(c["peak_insertion_depth_mm"], "mm"),
         fmt(c["peak_contact_force_N"], "N"), fmt(c["peak_contact_depth_mm"], "mm"),
         yn(c["chamfer_crossed"]), yn(c["wedging"]), yn(c["wedging_exact"]), yn(c["jamming"]),
         yn(c["wobble_ok"]), deg(c["jamming_angle_rad"]), yn(c["model_valid"])]
        for k, c in enumerate(cases)], "Cases: peak forces and the success conditions"))
    f = np.where(np.isfinite(res.peak_contact_force), res.peak_contact_force, -np.inf)
    order, seen = [], set()
    for i in np.argsort(-f, kind="stable"):  # worst first, one of each mirror pair
        p = res.frame
        key = (round(float(p.e[i]), 9), round(float(p.th0[i]), 12), round(float(p.mu[i]), 9),
               round(float(p.R[i] - p.r[i]), 12))
        if key not in seen and len(order) < MAX_CASES:
            seen.add(key)
            order.append(int(i))
    worst = order[0]
    b.extend(equations(res, worst, f"Equations at case {worst + 1} (largest peak contact force)"))
    b.append(Heading("Insertion histories"))
    labels = [f"case {i + 1}\neps0 = {num(res.eps0[i], 3)} mm, theta0 = "
              f"{num(math.degrees(res.theta0[i]), 3)} deg, mu = {num(res.frame.mu[i], 3)}"
              + (f", c = {num(cases[i]['clearance_ratio'], 3)}" if bands else "")
              for i in order]
    what = ("every case" if len(order) == len(res) else
            f"the {len(order)} cases of largest peak contact force (mirror images "
            f"(eps0, theta0) -> (-eps0, -theta0) shown once)")
    b.extend(figure_blocks(res, order, labels, what))
    return b

"""Study report and yield report: blocks of :mod:`rcc_opt.report.doc`, rendered by
:func:`rcc_opt.report.write_blocks` (markdown + PNG, PDF through typst)."""
from __future__ import annotations

import numpy as np

from .. import __version__
from ..report.doc import Bullets, Figure, Heading, Para, Table, Title
from ..report.figures import new_figure
from ..report.content import SPEC_VAR, VAR_TEXT
from ..report.fmt import SOFT_BREAK, fmt, num, spec_source, words
from ..report.write import write_blocks
from ..units import base_unit


def _short(name: str) -> str:
    """A constraint name for a narrow table cell: 'K_x min', 'chamfer crossed'."""
    parts = name.split(".")  # support.<key>.<min|max> for a support bound
    if len(parts) == 3 and parts[0] == "support" and parts[1] in SPEC_VAR:
        return f"{VAR_TEXT[SPEC_VAR[parts[1]]][1]} {parts[2]}"
    return words(name)


OUT = (("Kx", "K_x (N/mm)", True), ("Ktheta", "K_theta (N mm/rad)", True),
       ("Lg", "L_g (mm)", False), ("objective", "objective (N)", False))
STATUS_STYLE = {"infeasible": ("x", "#d62728"), "failed": ("s", "#ff7f0e")}


def objective_label(objective: str | None) -> str:
    """'worst-case peak contact force (N)' for objective.minimize = peak_contact_force."""
    return f"worst-case {words(objective)} (N)" if objective else "objective (N)"


def _mark_without_design(ax, x, status):
    """Infeasible and failed points have no K_x, K_theta, L_g or objective: they are marked on
    the x axis itself (x in data, y in axes coordinates), below every value, never at a y that
    reads as a result (they were drawn at the lowest optimal value, which looked like a design)."""
    for st, (m, c) in STATUS_STYLE.items():
        bad = (status == st)
        if bad.any():
            ax.plot(x[bad], np.zeros(int(bad.sum())), m, color=c, ms=7, clip_on=False,
                    transform=ax.get_xaxis_transform(), label=f"{st} (no design)", zorder=5)


def _label(axis) -> str:
    u = axis.shown[0]
    return f"{axis.key} ({u})" if u else axis.key


def _plain_log_labels(axis):
    """Tick labels of a log axis as the tables print numbers (5000, not 5 x 10^3; matplotlib's
    minor labels are large mathtext).  With two or more decades marked in view the minor ticks
    are unlabelled; with fewer, those at 2 and 5 times a power of ten are labelled, and on a
    range under a factor of 3 every minor tick is."""
    import math

    from matplotlib.ticker import FuncFormatter, NullFormatter

    axis.set_major_formatter(FuncFormatter(lambda v, _: num(v, 3)))
    lo, hi = axis.get_view_interval()
    if not 0 < lo < hi:
        return
    majors = math.floor(math.log10(hi)) - math.ceil(math.log10(lo)) + 1
    if majors >= 2:
        axis.set_minor_formatter(NullFormatter())
        return
    every = hi / lo < 3

    def minor(v, _):
        m = v / 10 ** math.floor(math.log10(v) + 1e-9)
        return num(v, 3) if every or round(m) in (2, 5) and abs(m - round(m)) < 1e-6 else ""

    axis.set_minor_formatter(FuncFormatter(minor))


# a column whose optimal values differ by at most this (relative) over a sweep is drawn flat
FLAT_REL = 1e-6


def _flat_view(ax, y, log: bool) -> None:
    """View a column that hardly changes over the sweep (a support at its bound, a value the
    swept key does not move) as a flat line, +-5 % around it (log: a factor 1.25): matplotlib
    views its range, and a review's L_g axis over a change of 1e-13 mm was headed
    "1e-13+2.923729964" with ticks 57.003 to 62.004, which read as L_g near 60 mm."""
    y = np.asarray(y, float)
    y = y[np.isfinite(y)]
    if not y.size:
        return
    lo, hi = float(y.min()), float(y.max())
    v = 0.5 * (lo + hi)
    if hi - lo > FLAT_REL * abs(v):
        return
    if log:
        ax.set_ylim(v / 1.25, v * 1.25)
    else:
        d = 0.05 * abs(v) if v else 1.0
        ax.set_ylim(v - d, v + d)


def sweep_figure(df, axis, objective: str | None = None):
    """K_x, K_theta, L_g and the objective against one swept key; infeasible/failed marked on
    the x axis.  objective: the spec's objective.minimize, named on the objective's axis."""
    sub = df[df["sweep"].isin([axis.key, "factorial"])] if "sweep" in df else df
    fig = new_figure((7.2, 5.4), left=0.11, right=0.98, top=0.93, bottom=0.11, hspace=0.35,
                     wspace=0.3)
    axes = fig.subplots(2, 2).ravel()
    x = sub[axis.key].to_numpy(float) * axis.shown[1]
    ok = (sub["status"] == "optimal").to_numpy()
    log_x = axis.from_range and len(x) > 2 and np.all(x > 0) and np.allclose(
        np.diff(np.log(np.sort(x))), np.diff(np.log(np.sort(x)))[0])
    factorial = bool(len(sub)) and sub["sweep"].iloc[0] == "factorial"
    for ax, (col, lab, logy) in zip(axes, OUT):
        y = sub[col].to_numpy(float)
        if factorial:
            # one line per chain (the other keys fixed)
            for _, g in sub[ok].groupby("chain"):
                ax.plot(g[axis.key] * axis.shown[1], g[col], "o-", ms=4, lw=1)
        else:
            ax.plot(x[ok], y[ok], "o-", ms=4, lw=1.2, color="#1f77b4", label="optimal")
        _mark_without_design(ax, x, sub["status"].to_numpy())
        logy = logy and ok.any() and np.all(y[ok] > 0)
        if logy:
            ax.set_yscale("log")
        _flat_view(ax, y[ok], logy)  # before the labels, which depend on the view
        if logy:
            _plain_log_labels(ax.yaxis)
        else:
            # plain values (an offset of "+2.9237" beside the axis reads as part of the ticks)
            ax.yaxis.get_major_formatter().set_useOffset(False)
        if log_x:
            ax.set_xscale("log")
            _plain_log_labels(ax.xaxis)
        ax.set_xlabel(_label(axis), fontsize=8)
        ax.set_ylabel(objective_label(objective) if col == "objective" else lab, fontsize=8)
        ax.tick_params(which="both", labelsize=7)
        ax.grid(alpha=0.3)
    if any((sub["status"] == st).any() for st in STATUS_STYLE):
        axes[-1].legend(fontsize=7)
    fig.suptitle(f"optimal support against {axis.key}", fontsize=9)
    return fig


def pareto_figure(df, axis, sense, objective: str | None = None):
    fig = new_figure((6.0, 4.0), left=0.12, right=0.97, top=0.9, bottom=0.14)
    ax = fig.subplots()
    ok = (df["status"] == "optimal").to_numpy()
    x = df[axis.key].to_numpy(float) * axis.shown[1]
    y = df["objective"].to_numpy(float)
    front = df["pareto"].to_numpy(bool)
    # the front's designs are drawn once, in red; the light markers are the other optimal
    # designs (dominated), which were hidden under the front when every design was drawn light
    dom = ok & ~front
    if dom.any():
        ax.plot(x[dom], y[dom], "o", color="#9ecae1", ms=6, label="dominated designs")
    o = np.argsort(x[front])
    ax.plot(x[front][o], y[front][o], "o-", color="#d62728", ms=5, lw=1.2,
            label="Pareto front (non-dominated)")
    _mark_without_design(ax, x, df["status"].to_numpy())
    if axis.from_range and np.all(x > 0) and len(x) > 2 and x.max() / x.min() > 5:
        ax.set_xscale("log")
        _plain_log_labels(ax.xaxis)  # 1, 10 as in the sweep figures, not 10^0, 10^1
    ax.set_xlabel(f"{_label(axis)}, {sense}d", fontsize=8)
    ax.set_ylabel("certified " + objective_label(objective), fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"objective against {axis.key} (epsilon constraint)", fontsize=9)
    return fig


def study_document(spec, plan, df, info: dict) -> list:
    lines = []
    if spec.description:
        lines.append(spec.description)
    lines += [f"spec: {spec_source(spec)}", f"spec sha256: {spec.sha256}",
              f"rcc_opt {__version__}; study {plan.study_hash}"]
    b: list = [Title(f"RCC trade study: {spec.name}", lines)]
    n = len(df)
    counts = df["status"].value_counts().to_dict()
    what = (f"a Pareto front of the objective ({spec.objective.replace('_', ' ')}) against "
            f"{plan.keys[0]} by epsilon constraints ({plan.sense} {plan.keys[0]})"
            if plan.mode == "pareto" else
            f"a {'factorial' if plan.combine == 'factorial' and len(plan.axes) > 1 else 'one-at-a-time'}"
            f" sweep of {', '.join(plan.keys)}")
    b.append(Para(f"The study is {what}: {n} points, each a full robust design of the spec with "
                  f"the point's values (K_x, K_theta, L_g chosen for the whole error box and "
                  f"certified on a {plan.n_grid} x {plan.n_grid} grid"
                  + ("; a point that repeats an earlier one's spec takes its design, see Run"
                     if plan.same_as else "") + "). Status: "
                  + ", ".join(f"{v} {k}" for k, v in counts.items()) + "."))
    b.append(Heading("Swept values"))
    rows = []
    for a in plan.axes:
        u, f = a.shown
        vals = ", ".join(num(v * f) for v in a.base)
        if f != 1.0:  # not the base unit: say what study.csv holds
            vals += f" (study.csv: {base_unit(a.kind)})"
        rows.append([a.key, u or "-", vals, a.path])
    b.append(Table(["key", "unit", "values", "spec"], rows))
    b.append(Heading("Results"))
    # dotted keys may break at their dots in the PDF, the unit below (no header runs into the
    # next); the markdown shows the key as written
    head = ["#", *[a.key.replace(".", "." + SOFT_BREAK) + (f" ({a.shown[0]})" if a.shown[0] else "")
                   for a in plan.axes], "status", "K_x N/mm", "K_theta N mm/rad", "L_g mm",
            "objective N"]
    if plan.mode == "pareto":
        head.append("front")
    head.append("active constraints")
    rows = []
    for _, r in df.iterrows():
        row = [str(r["point"]), *[num(r[a.key] * a.shown[1]) for a in plan.axes], r["status"],
               num(r["Kx"]), num(r["Ktheta"]), num(r["Lg"]), num(r["objective"])]
        if plan.mode == "pareto":
            row.append("yes" if r["pareto"] else "")
        row.append(", ".join(_short(c) for c in r["active"].split(";") if c) or "-")
        rows.append(row)
    b.append(Table(head, rows, "one row per point, in the order of study.csv"))
    bad = df[df["status"] != "optimal"]
    if len(bad):
        b.append(Heading("Infeasible and failed points"))
        b.append(Bullets([f"point {r['point']} ("
                          + ", ".join(f"{a.key} = {num(r[a.key] * a.shown[1])} {a.shown[0]}".rstrip()
                                      for a in plan.axes) + "): "
                          f"{r['status']}: {r['message']}" for _, r in bad.iterrows()]))
    b.append(Heading("Figures"))
    for k, a in enumerate(plan.axes):
        b.append(Figure(f"fig_sweep_{k}", f"Optimal K_x, K_theta, L_g and the certified worst-case "
                                          f"objective against {a.key}; infeasible points are marked "
                                          f"x and failed points squares on the x axis (they have "
                                          f"no design).", sweep_figure(df, a, spec.objective)))
    if plan.mode == "pareto":
        b.append(Figure("fig_pareto", f"Pareto front: certified worst-case objective against "
                                      f"{plan.keys[0]}; red: non-dominated designs, light blue: "
                                      f"dominated ones.",
                        pareto_figure(df, plan.axes[0], plan.sense, spec.objective)))
    b.append(Heading("Run"))
    t = df.loc[[i not in plan.same_as for i in df["point"]], "solve_time_s"]
    repeats = {}
    for i, j in plan.same_as.items():
        repeats.setdefault(j, []).append(i)
    b.append(Bullets([f"executor: {info.get('executor', '-')}; points solved in this run: "
                      f"{info.get('computed', '-')} of {n}; wall time {fmt(info.get('elapsed_s'), 's')}",
                      f"chunks (warm-start chain pieces, at most {plan.chunk_size} points): "
                      f"{len(plan.chunks)}; design time per point {fmt(t.min(), 's')} to "
                      f"{fmt(t.max(), 's')} (total {fmt(t.sum(), 's')})",
                      *[f"point{'s' if len(v) > 1 else ''} {', '.join(map(str, v))} "
                        f"{'are' if len(v) > 1 else 'is'} the same spec as point {j} (every "
                        f"swept key at its base value): its design, copied, not solved again"
                        for j, v in repeats.items()],
                      "files: study.csv, study.parquet (the table), points/NNNN.json (one "
                      "record per point), study.json (the plan)"]))
    return b


def write_study_report(spec, plan, df, out, formats=("md", "pdf"), info=None):
    return write_blocks(study_document(spec, plan, df, info or {}), out, formats)


# ------------------------------------------------------------------------------ yield

def histogram_figure(values, edges, counts, pct: dict, certified=None, inside_max=None):
    """Histogram of the peak contact forces with their p50/p95/p99, and, when given, the
    certified worst case of the design (N) and the largest force of the samples inside the
    error box it is certified on."""
    fig = new_figure((6.0, 3.6), left=0.12, right=0.97, top=0.9, bottom=0.15)
    ax = fig.subplots()
    ax.stairs(counts, edges, fill=True, color="#9ecae1", edgecolor="#3182bd")
    for name, v, ls in (("p50", pct.get("p50"), "-"), ("p95", pct.get("p95"), "--"),
                        ("p99", pct.get("p99"), ":")):
        if v is not None:
            ax.axvline(v, color="#d62728", ls=ls, lw=1, label=f"{name} = {num(v)} N")
    for label, v, ls, c in (("certified worst case", certified, "-", "k"),
                            ("largest inside the error box", inside_max, (0, (4, 2)), "#ff7f0e")):
        if v is not None:  # dashed on top: it may sit just under the certified value
            ax.axvline(v, color=c, ls=ls, lw=1.2, label=f"{label} = {num(v)} N")
    ax.set_xlabel("peak normal contact force (N)", fontsize=8)
    ax.set_ylabel("samples", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7)
    ax.set_title("peak contact force of the insertions that cross the chamfer", fontsize=9)
    return fig


def yield_document(spec, doc: dict, fig) -> list:
    y = doc["yield"]
    s = doc["support"]
    lines = ([spec.description] if spec.description else []) + [
        f"spec: {spec_source(spec)}", f"spec sha256: {spec.sha256}", f"rcc_opt {__version__}"]
    b: list = [Title(f"RCC insertion yield: {spec.name}", lines)]
    d = doc["distribution"]
    b.append(Para(f"{doc['samples']} insertions (seed {doc['seed']}) with errors drawn from a "
                  f"{d['kind']} distribution; support {doc['support_source']}: K_x = "
                  f"{num(s['Kx_N_per_mm'])} N/mm, K_theta = {num(s['Ktheta_Nmm_per_rad'])} N mm/rad, "
                  f"L_g = {num(s['Lg_mm'])} mm. An insertion succeeds when the chamfer is crossed, "
                  f"without wedging and without jamming (and inside the model's validity)."))
    b.append(Table(["quantity", "value"], [
        ["yield", f"{num(y['fraction'], 6)} ({y['successes']} of {doc['samples']})"],
        ["95 % Wilson interval", f"{num(y['ci95'][0], 6)} to {num(y['ci95'][1], 6)}"],
        *[[f"fraction {k.replace('_', ' ')}", num(v, 4)] for k, v in doc["failures"].items()]],
        "Yield and failures, as fractions of all the samples; a sample that crosses the chamfer "
        "can fail in several ways (wedging, jamming, outside the model) and counts in each, so "
        "the failure fractions may add up to more than 1 - yield"))
    rows = [[k, fmt(v, "N")] for k, v in doc["peak_contact_force_N"].items() if k != "n"]
    b.append(Table(["peak contact force percentile", "value"], rows,
                   f"over the {doc['peak_contact_force_N']['n']} insertions that cross the chamfer"))
    box = doc.get("inside_box")
    if box is not None:
        chk = box.get("clearance_check")
        fr = "its friction" if spec.friction.fixed else "its friction range"
        ranges = (f"{fr} and diameter ranges" if chk is None else
                  f"{fr} with at least the nominal diametral clearance of "
                  f"{fmt(chk['nominal_clearance_mm'], 'mm')}")
        text = (f"{num(100 * box['fraction'], 4)} % of the samples fall inside the spec's error "
                f"box and {ranges}, the region the support is "
                f"{'certified' if doc.get('design') else 'meant'} for")
        if chk is not None:
            # the hole is fixed: certified at its clearance only, more clearance checked
            text += (" (the hole diameter is fixed, so the support is "
                     f"{'certified' if doc.get('design') else 'meant'} for that clearance only; ")
            text += ("no inside sample with more clearance crossed the chamfer, so there was "
                     "nothing to check, see the note)" if chk["n_compared"] == 0 else
                     "that more clearance does not raise the peak contact force was checked on "
                     f"each of the {chk['n_compared']} inside samples with more, see the note)"
                     if chk["n_raised"] == 0 else
                     f"but {chk['n_raised']} of the {chk['n_compared']} inside samples with more "
                     f"clearance have a higher peak contact force than at the nominal clearance, "
                     f"by up to {fmt(chk['max_raise_N'], 'N')}, see the note)")
        des = doc.get("design") or {}
        if box["peak_contact_force_max_N"] is not None:
            text += (f"; the largest peak contact force among them is "
                     f"{fmt(box['peak_contact_force_max_N'], 'N')}")
            if des.get("objective") is not None and spec.objective == "peak_contact_force":
                text += f", against the certified worst case of {fmt(des['objective'], 'N')}"
        mx = doc["peak_contact_force_N"].get("max")
        if box["fraction"] < 1 and mx is not None:
            why = []
            if d["kind"] == "normal":
                why.append("the normal error draws are not truncated")
            dist = spec.distribution or {}
            if dist.get("friction_sigma") is not None:
                why.append("the friction is drawn with friction_sigma")
            if dist.get("clearance_sigma") is not None and chk is not None:
                why.append(f"the clearance is drawn with clearance_sigma (peg at its mean "
                           f"diameter; the {num(100 * chk['fraction_less_clearance'], 4)} % with "
                           f"less than the nominal clearance, the errors and friction in range, "
                           f"count as outside)")
            elif dist.get("clearance_sigma") is not None:
                why.append("the clearance is drawn with clearance_sigma (peg at its mean diameter, "
                           "the hole checked against its own band)")
            text += (f". Samples fall outside because {' and '.join(why) or 'of the draws'}; "
                     f"they account for the rest, up to the maximum of {fmt(mx, 'N')}")
        b.append(Para(text + "."))
    b.append(Table(["sampled quantity", "how"], [[k, v] for k, v in d["description"].items()]))
    if fig is not None:
        b.append(Figure("fig_yield_histogram", "Distribution of the peak normal contact force, "
                        "with its percentiles (red), the design's certified worst case (black) "
                        "and the largest force of the samples inside the error box (orange).",
                        fig))
    for n in doc.get("notes", []):
        b.append(Para("Note: " + n))
    return b


def write_yield_report(spec, doc, fig, out, formats=("md", "pdf")):
    return write_blocks(yield_document(spec, doc, fig), out, formats)

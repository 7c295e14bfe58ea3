"""Report figures (matplotlib, Agg backend, imported lazily).

Every builder takes result objects (a :class:`~rcc_opt.model.cases.CaseResults` and the indices
of the cases to draw, the depth histories of :func:`~rcc_opt.model.cases.history`, or the
problem's grid evaluation) and returns a :class:`matplotlib.figure.Figure`; nothing here
re-derives a force.  Units: N, mm, rad (angles on the tilt axes in rad, as in Whitney 1982).
"""
from __future__ import annotations

import numpy as np

# One colour per configuration, shared by every figure (the near family warm, far family cool).
CONFIG_COLORS = {
    "chamfer": "#f4c27a",
    "one_point_lip": "#9ecae1",
    "one_point_tip": "#c6dbef",
    "line": "#d9d9d9",
    "two_point": "#fc9272",
    "two_point_reverse": "#fcbba1",
    "one_point_lip_far": "#a1d99b",
    "one_point_tip_far": "#c7e9c0",
    "line_far": "#bdbdbd",
    "blocked": "#969696",
}
# the variants of a configuration share its colour family and are hatched besides (a newcomer
# could not tell the light blue of one-point tip contact from that of lip contact)
CONFIG_HATCH = {"one_point_tip": "///", "two_point_reverse": "///", "one_point_tip_far": "///"}
# wedging lines, one colour per friction: none of the first two cases' colours (A red, B blue)
FRICTION_COLORS = ("#ff7f0e", "#9467bd", "#8c564b", "#e377c2")
CASE_COLORS = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")


def _mpl():
    """Import matplotlib on first use, Agg backend (pyplot is never needed: the builders make
    bare Figure objects, so no global figure state is kept)."""
    import sys

    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    return matplotlib


def new_figure(figsize, **adjust):
    """A Figure not registered with pyplot (no global state, freed with the object).  Fixed
    margins (``adjust``: subplots_adjust arguments) instead of a layout engine: the layout
    engines redo the tick layout several times per save, which triples the rendering time."""
    _mpl()
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    if adjust:
        fig.subplots_adjust(**adjust)
    return fig


def save(fig, path, **kw):
    fig.savefig(path, dpi=kw.pop("dpi", 110), **kw)
    return path


def _segments(h):
    """Contiguous runs of one configuration in a history: [(name, depth0, depth1)]."""
    names = h["configuration"].to_numpy()
    l = h["depth"].to_numpy()
    out = []
    start = 0
    for k in range(1, len(names) + 1):
        if k == len(names) or names[k] != names[start]:
            out.append((names[start], l[start], l[k - 1]))
            start = k
    return [s for s in out if s[0] != "free" and s[2] > s[1]]


def _short_ticks(axis):
    """Tick labels of at most about 5 characters (a power of ten beside the axis beyond 1e-2 ..
    1e4): the margins are fixed (new_figure), and a failed design's tilt axis at "-0.0010" ran
    its label out of the figure."""
    from matplotlib.ticker import ScalarFormatter

    f = ScalarFormatter()
    f.set_powerlimits((-2, 4))
    axis.set_major_formatter(f)
    axis.get_offset_text().set_fontsize(7)


def history_figure(histories, labels):
    """Whitney (1982) Figs. 20-25 style: F_z, F_x, M and theta against depth, one column per
    case, the background shaded by contact configuration.  ``histories``: DataFrames of
    :func:`rcc_opt.model.cases.history`."""
    n = len(histories)
    W = 3.3 * n + 0.9
    fig = new_figure((W, 7.8), left=0.85 / W, right=1 - 0.4 / W, top=0.93, bottom=0.15,
                     hspace=0.12, wspace=0.45)
    axes = fig.subplots(4, n, sharex="col", squeeze=False)
    rows = (("F_z", "F_z, normal force (N)"), ("F_x", "lateral force F_x (N)"),
            ("M", "moment M (N mm)"), ("theta", "tilt theta (rad)"))
    # fewer, shorter tick labels: the tick layout is most of the rendering time
    seen = {}
    for j, (h, lab) in enumerate(zip(histories, labels)):
        segs = _segments(h)
        for i, (key, ylabel) in enumerate(rows):
            ax = axes[i, j]
            for name, a, b in segs:
                p = ax.axvspan(a, b, facecolor=CONFIG_COLORS.get(name, "#eeeeee"), alpha=0.6,
                               lw=0, hatch=CONFIG_HATCH.get(name), edgecolor="0.55")
                seen.setdefault(name, p)
            ax.plot(h["depth"], h[key], color="k", lw=1.2)
            if key == "F_z":
                normal, = ax.plot(h["depth"], h["contact_force"], color="#d62728", lw=1.0,
                                  ls="--")
            ax.axhline(0, color="0.5", lw=0.5)
            ax.set_ylabel(ylabel)
            _short_ticks(ax.yaxis)
            ax.grid(alpha=0.3, lw=0.5)
        axes[0, j].set_title(lab, fontsize=8)
        axes[-1, j].set_xlabel("depth l (mm)")
    # one legend below the panels (none over the curves): the configurations, then the dashed
    # largest normal force of the top row
    ncol = min(len(seen) + 1, 3)
    fig.legend([seen[k] for k in seen] + [normal],
               [k.replace("_", " ") for k in seen] + ["largest normal force (N), top row"],
               loc="lower center", ncol=ncol, fontsize=8,
               title="configuration (shading)", title_fontsize=8)
    # room below the panels for the depth labels and the legend's title and rows (with 3 rows
    # the fixed bottom of 0.15 let the legend cover the lower half of "depth l (mm)")
    rows = -(-(len(seen) + 1) // ncol)
    fig.subplots_adjust(bottom=0.075 + 0.026 * (rows + 1))
    return fig


def lifecycle_figure(res, idx, labels, histories):
    """Life-cycle plot (Whitney 1982, Figs. 6, 8): |theta| against depth l on log axes, with the
    wobble limit theta_m = sqrt(2c) [15], the wedging angle theta_w = c/mu [50], the two-point
    geometry theta = cD/l [14] and the wedging depth l_w = mu d [49] of each case."""
    from .physics import case_constants

    # the legend below the axes: inside them it covered the start of the curves once the depth
    # axis began just below them (it had an empty decade to itself)
    fig = new_figure((6.4, 5.0), left=0.12, right=0.97, top=0.97, bottom=0.23)
    ax = fig.subplots()
    lmax = float(max(res.depth[i] for i in idx))
    lines = {}  # each limit drawn once: (kind, value) -> (label, its friction or None)
    fric = {}  # friction -> colour of its wedging lines
    tmax = 0.0
    lmin = lmax  # the least depth drawn: the axis starts just below it (depths <= 0 are not drawn)
    for k, (i, lab, h) in enumerate(zip(idx, labels, histories)):
        col = CASE_COLORS[k % len(CASE_COLORS)]
        q = case_constants(res, i)
        l = h["depth"].to_numpy()
        th = np.abs(h["theta"].to_numpy())
        ok = (l > 0) & (th > 1e-9)
        ax.plot(l[ok], th[ok], color=col, lw=1.6, label=lab.split("\n")[0])
        if ok.any():
            lmin = min(lmin, float(l[ok].min()))
        if np.isfinite(res.l2[i]):
            ax.plot([res.l2[i]], [abs(res.theta2[i])], "o", color=col, ms=6, mfc="none")
        tmax = max(tmax, q["theta_m"])
        lines.setdefault(("cD", round(q["cD"], 9)),
                         (f"two-point geometry theta = cD/l (cD = {q['cD']:.3g} mm)", None))
        lines.setdefault(("m", round(q["theta_m"], 9)),
                         (f"wobble limit theta_m = sqrt(2c) = {q['theta_m']:.3g} rad", None))
        mu = round(q["mu"], 9)
        fric.setdefault(mu, FRICTION_COLORS[len(fric) % len(FRICTION_COLORS)])
        lines.setdefault(("w", round(q["theta_w"], 9)),
                         (f"wedging angle theta_w = c/mu = {q['theta_w']:.3g} rad "
                          f"(mu = {q['mu']:.3g})", mu))
        lines.setdefault(("lw", round(q["l_w"], 9)),
                         (f"wedging depth l_w = mu d = {q['l_w']:.3g} mm (mu = {q['mu']:.3g})", mu))
    # the wedging angle and depth of one friction in one colour (dashed across, dotted up)
    styles = {"m": ("0.3", "-."), "w": (None, "--"), "lw": (None, ":"), "cD": ("0.45", (0, (1, 2)))}
    for (kind, val), (lab, mu) in lines.items():
        col, ls = styles[kind]
        if mu is not None:
            col = fric[mu]
        if kind == "cD":
            ll = np.geomspace(val / (1.5 * tmax), lmax, 100)
            ax.plot(ll, val / ll, color=col, lw=1.0, ls=ls, label=lab)
            lmin = min(lmin, float(ll[0]))
        elif kind == "lw":
            ax.axvline(val, color=col, lw=0.9, ls=ls, label=lab)
            if val > 0:
                lmin = min(lmin, val)
        else:
            ax.axhline(val, color=col, lw=0.9, ls=ls, label=lab)
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

    ax.set_xscale("log")
    ax.set_yscale("log")
    for axis in (ax.xaxis, ax.yaxis):  # plain labels (mathtext 10^n is slow), no minor ticks
        axis.set_major_locator(LogLocator(base=10))
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        axis.set_minor_locator(NullLocator())
    # from just below the least depth drawn (it was fixed at 0.01 mm: an empty decade where the
    # histories begin at 0.1 mm), but at least a decade wide
    ax.set_xlim(min(0.7 * lmin, lmax / 10), lmax * 1.05)
    ax.set_ylim(top=3 * tmax)
    ax.set_xlabel("depth l (mm)")
    ax.set_ylabel("peg tilt |theta| (rad)")
    ax.grid(alpha=0.3, lw=0.4)  # major only: minor log gridlines double the drawing time
    fig.legend(*ax.get_legend_handles_labels(), fontsize=6.5, loc="lower center", ncol=2,
               bbox_to_anchor=(0.5, 0.0))
    return fig


def jamming_figure(res, idx, labels, histories, n_lambda=4):
    """Jamming diagram (Whitney 1982, Fig. 11): the parallelogram
    |M/(r F_z) + mu (1 + lambda) F_x/F_z| <= lambda, |F_x/F_z| <= 1/mu [55], [56] at several
    depths (lambda = l/(2 r mu) [29]) with each case's force ratios during contact."""
    from .physics import case_constants

    n = len(idx)
    W = 4.0 * n + 0.6
    fig = new_figure((W, 4.4), left=0.8 / W, right=1 - 0.35 / W, top=0.89, bottom=0.12,
                     wspace=0.5)
    axes = fig.subplots(1, n, squeeze=False)[0]
    import matplotlib

    for ax, i, lab, h in zip(axes, idx, labels, histories):
        q = case_constants(res, i)
        mu, r = q["mu"], q["r"]
        d = h[(h["depth"] > 0) & (h["F_z"] > 1e-9)]
        depth = float(res.depth[i])
        l2, ls = res.l2[i], res.lstar[i]
        if np.isfinite(l2):
            ds = sorted({float(l2), float(ls), 0.5 * depth, depth})
        else:
            ds = [depth / 8, depth / 4, depth / 2, depth]
        ds = ds[:n_lambda]
        cmap = matplotlib.colormaps["viridis"]
        for k, l in enumerate(ds):
            lam = l / (2 * r * mu)
            x = np.array([1 / mu, 1 / mu, -1 / mu, -1 / mu, 1 / mu])
            y = np.array([lam, -lam, -lam, lam, lam]) - mu * (1 + lam) * x
            ax.plot(x, y, color=cmap(k / max(len(ds) - 1, 1)), lw=1.0,
                    label=f"l = {l:.3g} mm (\u03bb = {lam:.3g})")
        if len(d):
            X = d["F_x"].to_numpy() / d["F_z"].to_numpy()
            Y = d["M"].to_numpy() / (r * d["F_z"].to_numpy())
            sc = ax.scatter(X, Y, c=d["depth"], s=6, cmap="magma", zorder=3, rasterized=True)
            cb = fig.colorbar(sc, ax=ax, shrink=0.8)
            cb.set_label("depth l (mm)")
        ax.set_xlabel("F_x / F_z (-)")
        ax.set_ylabel("M / (r F_z) (-)")
        ax.set_title(lab, fontsize=8)
        ax.grid(alpha=0.3, lw=0.5)
        # 7.5 pt: the PDF scales the figure to the text width (two panels: to about 70 %)
        ax.legend(fontsize=7.5, loc="upper right", handlelength=1.5, borderaxespad=0.3)
    return fig


def _box_views(box):
    """(x_span, t_span, zoom) of the error-box figure: half-widths of the limits view (mm, deg)
    and whether the box fills less than a quarter of it in either direction, so that a second
    panel shows the box alone (``box``: :func:`rcc_opt.report.physics.box_map`)."""
    e, t = box["eps0"], np.degrees(box["theta0"])
    xl = box["chamfer_limit"]
    x_span = max(abs(e[0]), abs(e[-1]), abs(xl[0]), abs(xl[1])) * 1.12
    t_span = max(abs(t[0]), abs(t[-1]), np.degrees(box["theta_w"])) * 1.25
    return x_span, t_span, bool((t[-1] - t[0]) < 0.5 * t_span or (e[-1] - e[0]) < 0.5 * x_span)


def box_zoomed(box) -> bool:
    """Whether :func:`error_box_figure` draws the zoomed second panel for ``box``."""
    return _box_views(box)[2]


def error_box_figure(box):
    """The error box in the (eps0, theta0) plane: heat map of the peak contact force (largest
    over friction and clearance extremes, from the problem's 41 x 41 grid evaluation), the
    wedging limit |theta0 + s eps0| < c/mu [53], [54] and the chamfer limits |eps0| < w + cR
    [51] of the design (shifted by the payload sag, if any), the certified worst case marked.
    When the box fills less than a quarter of that view in either direction (it is usually far
    inside the limits), a second panel shows the box alone, zoomed, with the same colours.
    ``box``: the dict of :func:`rcc_opt.report.physics.box_map`."""
    e, t, F = box["eps0"], np.degrees(box["theta0"]), box["peak_contact_force"]
    xl = box["chamfer_limit"]
    x_span, t_span, zoom = _box_views(box)
    if zoom:
        fig = new_figure((9.6, 4.6), left=0.08, right=0.92, top=0.93, bottom=0.24, wspace=0.3)
        ax, az = fig.subplots(1, 2)
    else:
        # room on the right for the colour bar, its tick labels and its two-line label
        fig = new_figure((6.4, 5.2), left=0.12, right=0.84, top=0.97, bottom=0.21)
        ax, az = fig.subplots(), None
    norm = None
    # the zoomed panel's margins around the box (mm, deg); an axis without error gets a fixed one
    pe, pt = 0.04 * (e[-1] - e[0]) or 0.05, 0.04 * (t[-1] - t[0]) or 0.005

    # cell edges halfway between the grid points, the outer ones on the box itself: each cell
    # shows its grid point's value and the map ends at the box's outline
    def edges(v, pad):
        if v[-1] - v[0] <= 0:  # no error on this axis: a band at its value, within the margin
            return v[0] + 0.4 * pad * np.linspace(-1, 1, len(v) + 1)
        return np.r_[v[0], 0.5 * (v[:-1] + v[1:]), v[-1]]

    ee, te = edges(e, pe), edges(t, pt)
    for a in (ax, az):
        if a is None:
            continue
        m = a.pcolormesh(ee, te, F.T, shading="flat", cmap="viridis", rasterized=True, norm=norm)
        norm = m.norm
        a.plot([e[0], e[-1], e[-1], e[0], e[0]], [t[0], t[0], t[-1], t[-1], t[0]], color="k",
               lw=1.2, label="error box" if a is ax else None)
        w = box["worst"]
        if w is not None:
            a.plot([w[0]], [np.degrees(w[1])], marker="*", color="#d62728", ms=14, mec="w",
                   label=box["worst_label"] if a is ax else None,
                   ls="none", clip_on=False)
        a.set_xlabel("initial lateral error eps0 (mm)")
        a.set_ylabel("initial angular error theta0 (deg)")
    cb = fig.colorbar(m, ax=[a for a in (ax, az) if a is not None], fraction=0.05, pad=0.03)
    cb.set_label("worst of friction and clearance:\npeak contact force (N)")
    x = np.linspace(-x_span, x_span, 50)
    for sgn in (1, -1):
        ax.plot(x, np.degrees(sgn * box["theta_w"] - box["s"] * (x + box["sag"][0]) - box["sag"][1]),
                color="#d62728", lw=1.3, ls="--",
                label="wedging limit |theta0 + s eps0| = c/mu [53]" if sgn > 0 else None)
    for k, xv in enumerate(xl):
        ax.axvline(xv, color="#ff7f0e", lw=1.3, ls="-.",
                   label="chamfer limit |eps0| = w + cR [51]" if k == 0 else None)
    ax.set_xlim(-x_span, x_span)
    ax.set_ylim(-t_span, t_span)
    if az is not None:
        ax.set_title("the box and the limits of the design", fontsize=8)
        az.set_title("the box, zoomed", fontsize=8)
        az.set_xlim(e[0] - pe, e[-1] + pe)
        az.set_ylim(t[0] - pt, t[-1] + pt)
    fig.legend(*ax.get_legend_handles_labels(), fontsize=7, loc="lower center", ncol=2,
               bbox_to_anchor=(0.5, 0.0))
    return fig

"""Sanity checks of the exact (large-angle, rigid-body) reference solver rcc_opt.exact.

The equilibrium / complementarity check below is written independently of the solver: it
rebuilds every contact from the reported pose with *sharp* hole edges (lip point (+-R, 0),
chamfer line, wall line) and plain formulas, so it tolerates errors of order the edge
rounding radius rho only.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from rcc_opt.exact import simulate_exact

BASE = dict(r=6.336, R=6.3525, chamfer_width=2.0, chamfer_angle=math.radians(45.0), mu=0.1,
            Kx=7.0, Kt=53000.0, Lg=45.0, eps0=1.35, theta0=0.0, depth=42.0)

CASES = {
    "reference": {},
    "Lg1": dict(Lg=1.0),
    "opposed": dict(eps0=0.5, theta0=-0.01),
    "Lg0.3": dict(Lg=0.3),
}

_cache: dict = {}


def run(**kw):
    p = dict(BASE)
    p.update(kw)
    key = tuple(sorted(p.items()))
    if key not in _cache:
        t0 = time.perf_counter()
        res = simulate_exact(**p)
        _cache[key] = (res, time.perf_counter() - t0, p)
    return _cache[key]


# ----------------------------------------------------------------------------------------
# independent equilibrium / complementarity check
# ----------------------------------------------------------------------------------------
def check_row(row, p, rho):
    """Return a list of violated conditions (empty if the row is consistent)."""
    r, R, w, alpha, mu = p["r"], p["R"], p["chamfer_width"], p["chamfer_angle"], p["mu"]
    Kx, Kt, Lg, eps0, th0 = p["Kx"], p["Kt"], p["Lg"], p["eps0"], p["theta0"]
    sig = (1 if eps0 > 0 else -1) if eps0 != 0 else ((1 if th0 > 0 else -1) if th0 != 0 else 1)
    th = row["theta"]
    Tx, Tz = row["x_tip"], -row["depth"]
    a = np.array([math.sin(th), math.cos(th)])
    n = np.array([math.cos(th), -math.sin(th)])
    T = np.array([Tx, Tz])
    C = T + Lg * a
    U0 = eps0 + Lg * math.sin(th0)
    U = row["U"]
    bad = []
    if abs(C[0] - U) > 1e-9:
        bad.append("compliance centre not on axis")
    tol = 4 * rho + 1e-9
    near_corner = T + sig * r * n
    far_corner = T - sig * r * n
    forces = []  # (point, force vector)
    for name in ("f_near_lip", "f_far_lip", "f_near_tip", "f_far_tip", "f_chamfer"):
        if row[name] < -1e-9:
            bad.append(f"{name} negative")
    Nl = row["f_near_lip"]
    if Nl > 0:
        q = np.array([sig * R, 0.0])
        forces.append((q, Nl * (-sig * n + mu * a)))
        xi, eta = (q - T) @ n, (q - T) @ a
        if abs(sig * xi - r) > tol or eta < -tol:
            bad.append("near lip force without contact")
    Nl = row["f_far_lip"]
    if Nl > 0:
        q = np.array([-sig * R, 0.0])
        forces.append((q, Nl * (sig * n + mu * a)))
        xi, eta = (q - T) @ n, (q - T) @ a
        if abs(-sig * xi - r) > tol or eta < -tol:
            bad.append("far lip force without contact")
    Nt = row["f_near_tip"]
    if Nt > 0:
        forces.append((near_corner, Nt * np.array([-sig, mu])))
        if abs(near_corner[0] - sig * R) > tol or near_corner[1] > tol:
            bad.append("near tip force without contact")
    Nt = row["f_far_tip"]
    if Nt > 0:
        forces.append((far_corner, Nt * np.array([sig, mu])))
        if abs(far_corner[0] + sig * R) > tol or far_corner[1] > tol:
            bad.append("far tip force without contact")
    Nc = row["f_chamfer"]
    cone = None
    if Nc > 0:
        # the corner that lies on a chamfer line (normally the near corner on the near chamfer)
        best = None
        for P in (near_corner, far_corner):
            for s in (sig, -sig):
                e_s = np.array([-s * math.sin(alpha), math.cos(alpha)])
                dl = (P - np.array([s * R, 0.0])) @ e_s
                if best is None or abs(dl) < abs(best[0]):
                    best = (dl, P, s)
        dist_line, P, s = best
        e_ch = np.array([-s * math.sin(alpha), math.cos(alpha)])
        t_ch = np.array([s * math.cos(alpha), math.sin(alpha)])
        if abs(dist_line) > tol or P[1] < -tol or P[1] > w * math.tan(alpha) + tol:
            bad.append("chamfer force without contact")
        at_lip = np.hypot(P[0] - s * R, P[1]) < 10 * rho
        if at_lip:
            cone = (P, Nc, s, e_ch, t_ch)  # direction anywhere between chamfer and wall normals
        else:
            forces.append((P, Nc * (e_ch + mu * t_ch)))

    def tau_C(pt, F):  # moment about C, sense of increasing theta
        return (pt[1] - C[1]) * F[0] - (pt[0] - C[0]) * F[1]

    Fx = sum(F[0] for _, F in forces) + Kx * (U0 - U)
    Mo = sum(tau_C(pt, F) for pt, F in forces) + Kt * (th0 - th)
    if cone is not None:
        # the corner sits on the (rounded) lip: the force there must close the balance and
        # lie in the cone spanned by the chamfer and wall directions (with friction)
        P, Nc, s, e_ch, t_ch = cone
        Fx_need = -Fx
        # moment: tau_C(P, F) = -Mo  ->  (P_z - C_z) Fx - (P_x - C_x) Fz = -Mo
        Fz_need = ((P[1] - C[1]) * Fx_need + Mo) / (P[0] - C[0])
        F = np.array([Fx_need, Fz_need])
        d1 = e_ch + mu * t_ch
        d2 = np.array([-s, mu])
        ang = lambda v: math.atan2(v[1], s * v[0])  # noqa: E731
        lo, hi = sorted((ang(d1), ang(d2)))
        if not (lo - 1e-6 <= ang(F) <= hi + 1e-6):
            bad.append("lip-corner force outside friction-shifted cone")
        if abs(np.linalg.norm(F) - Nc * math.hypot(1, mu)) > 1e-6 * (1 + Nc):
            bad.append("lip-corner force magnitude")
        forces.append((P, F))
        Fx = sum(F_[0] for _, F_ in forces) + Kx * (U0 - U)
        Mo = sum(tau_C(pt, F_) for pt, F_ in forces) + Kt * (th0 - th)
    Nsum = sum(np.linalg.norm(F) for _, F in forces)
    if abs(Fx) > 1e-7 * (1 + Nsum):
        bad.append(f"horizontal balance {Fx:.3g}")
    if abs(Mo) > 5 * rho * Nsum + 1e-6 * (1 + Nsum):
        bad.append(f"moment balance {Mo:.3g}")
    # reported totals
    Fxc = sum(F[0] for _, F in forces)
    Fzc = sum(F[1] for _, F in forces)
    Mt = sum((pt[0] - T[0]) * F[1] - (pt[1] - T[1]) * F[0] for pt, F in forces)
    if abs(Fxc - row["Fx"]) > 1e-7 * (1 + Nsum) or abs(Fzc - row["Fz"]) > 1e-7 * (1 + Nsum):
        bad.append("reported Fx/Fz")
    if abs(Mt - row["M"]) > 5 * rho * Nsum + 1e-6 * (1 + Nsum):
        bad.append("reported M")
    # non-penetration of both corners into both hole sides (sharp geometry)
    h = w * math.tan(alpha)
    for P in (near_corner, far_corner):
        for s in (1, -1):
            x, z = s * P[0], P[1]
            slack = tol if abs(z) < 10 * rho else 1e-9
            if z <= 0 and x > R + slack:
                bad.append("corner inside wall")
            if 0 < z < h and x > R and z < min((x - R) * math.tan(alpha), h) - slack:
                bad.append("corner inside chamfer")
    # lips not inside the peg
    for s in (1, -1):
        q = np.array([s * R, 0.0])
        xi, eta = (q - T) @ n, (q - T) @ a
        if eta > tol and abs(xi) < r - tol:
            bad.append("lip inside peg")
    return bad


def check_history(res, p):
    out = []
    for _, row in res.history.iterrows():
        b = check_row(row, p, res.edge_radius)
        if b:
            out.append((row["depth"], row["configuration"], b))
    return out


# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(CASES))
def test_equilibrium_and_complementarity_every_row(name):
    res, dt, p = run(**CASES[name])
    assert res.stop_reason == "depth"
    assert res.chamfer_crossed
    bad = check_history(res, p)
    assert not bad, bad[:5]
    h = res.history
    assert h["depth"].iloc[-1] == pytest.approx(42.0, abs=1e-8)
    assert np.all(np.diff(h["travel"].to_numpy()) > 0)
    assert dt < 3.0


def test_check_function_can_fail():
    res, _, p = run()
    h = res.history
    i = int(np.argmax(h["f_near_tip"].to_numpy() + h["f_far_tip"].to_numpy()))
    row = h.iloc[i].copy()
    assert not check_row(row, p, res.edge_radius)
    row2 = row.copy()
    row2["f_far_tip"] *= 1.01
    assert check_row(row2, p, res.edge_radius)
    row3 = row.copy()
    row3["theta"] += 1e-4
    assert check_row(row3, p, res.edge_radius)
    row4 = row.copy()
    row4["M"] = -row4["M"]
    assert check_row(row4, p, res.edge_radius)


@pytest.mark.parametrize("name", ["reference", "opposed"])
def test_mirror_symmetry(name):
    kw = dict(CASES[name])
    res, _, p = run(**kw)
    kw_m = dict(kw)
    kw_m["eps0"] = -p["eps0"]
    kw_m["theta0"] = -p["theta0"]
    resm, _, pm = run(**kw_m)
    assert resm.configurations == res.configurations
    assert not check_history(resm, pm)
    for (a, b1, c1), (a2, b2, c2) in zip(res.segments, resm.segments):
        assert a == a2 and b1 == pytest.approx(b2, abs=1e-6) and c1 == pytest.approx(c2, abs=1e-6)
    assert resm.peak_insertion_force == pytest.approx(res.peak_insertion_force, rel=1e-9)
    assert resm.peak_contact_force == pytest.approx(res.peak_contact_force, rel=1e-9)
    h, hm = res.history, resm.history
    # the support travel is the same in both runs (the start height depends on |theta0|)
    d = np.linspace(h["travel"].iloc[0], h["travel"].iloc[-1], 400)
    for col, sgn in (("Fz", 1), ("theta", -1), ("Fx", -1), ("M", -1), ("x_tip", -1),
                     ("depth", 1), ("f_near_lip", 1), ("f_far_tip", 1), ("f_near_tip", 1),
                     ("f_far_lip", 1), ("f_chamfer", 1)):
        y = np.interp(d, h["travel"], h[col])
        ym = np.interp(d, hm["travel"], hm[col])
        scale = max(1e-12, np.abs(y).max())
        assert np.allclose(sgn * ym, y, atol=1e-7 * scale + 1e-12), col


def test_never_touches_is_free():
    res, _, p = run(eps0=0.01, theta0=0.0)
    assert res.configurations == ("free",)
    h = res.history
    for col in ("Fz", "Fx", "M", "f_near_lip", "f_near_tip", "f_far_lip", "f_far_tip", "f_chamfer"):
        assert np.all(h[col] == 0.0)
    assert np.allclose(h["theta"], 0.0) and np.allclose(h["x_tip"], 0.01)
    assert res.peak_insertion_force == 0.0 and res.l2 is None
    assert res.chamfer_crossed


def test_blocked_when_chamfer_missed():
    res, _, p = run(eps0=2.3)
    assert not res.chamfer_crossed
    assert res.configurations[-1] == "blocked"


def test_reference_structure_and_print():
    res, dt, p = run()
    assert res.configurations == ("free", "chamfer", "one_point_lip", "two_point", "one_point_lip")
    # the Fx / M identities of the support (exact, not small-angle)
    h = res.history
    u = p["eps0"] + p["Lg"] * math.sin(p["theta0"]) - h["U"]
    assert np.allclose(h["Fx"], -p["Kx"] * u, atol=1e-8)
    # exact form of Whitney's M = Kx Lg u - Kt (th - th0) (moment balance about the tip)
    M_id = (p["Kx"] * p["Lg"] * np.cos(h["theta"]) * u + p["Lg"] * np.sin(h["theta"]) * h["Fz"]
            + p["Kt"] * (p["theta0"] - h["theta"]))
    assert np.allclose(h["M"], M_id, atol=1e-8)
    # located boundaries: consecutive segments meet within the bisection tolerance in travel
    assert res.l2 < res.l2p < 42.0 and res.theta2 > 0
    print(f"\nreference: {dt:.2f} s, segments:")
    for s in res.segments:
        print("   ", s)
    print(f"   l2={res.l2:.4f} l2'={res.l2p:.4f} theta2={res.theta2:.6f}")
    print(f"   peak Fz={res.peak_insertion_force:.4f} N at l={res.peak_insertion_depth:.4f}")
    print(f"   peak N={res.peak_contact_force:.4f} N at l={res.peak_contact_depth:.4f}")


@pytest.mark.parametrize("name", ["Lg1", "opposed", "Lg0.3"])
def test_other_cases_print(name):
    res, dt, p = run(**CASES[name])
    expected = {
        "Lg1": ("free", "chamfer", "one_point_lip", "line"),
        "opposed": ("free", "chamfer", "one_point_tip", "two_point_reverse"),
        "Lg0.3": ("free", "chamfer", "one_point_tip"),
    }[name]
    assert res.configurations == expected
    print(f"\n{name}: {dt:.2f} s, {res.segments}")
    print(f"   peak Fz={res.peak_insertion_force:.4f} at {res.peak_insertion_depth:.4f}; "
          f"peak N={res.peak_contact_force:.4f} at {res.peak_contact_depth:.4f}; "
          f"final Fz={res.history['Fz'].iloc[-1]:.4f}")


def test_peak_refinement_beats_grid():
    res, _, p = run()
    h = res.history
    # a coarser run must not report a higher peak, and the refined peak is a local maximum
    coarse = simulate_exact(**p, max_step=0.2)
    assert coarse.peak_contact_force <= res.peak_contact_force + 1e-9
    assert coarse.peak_contact_force == pytest.approx(res.peak_contact_force, rel=1e-6)
    assert coarse.peak_contact_depth == pytest.approx(res.peak_contact_depth, abs=1e-3)


def test_edge_radius_convergence():
    out = []
    for rho in (1e-4, 1e-5, 1e-6):
        res = simulate_exact(**BASE, edge_radius=rho)
        out.append((res.l2, res.l2p, res.peak_insertion_force, res.peak_contact_force,
                    res.segments[1][2]))
        assert res.configurations == ("free", "chamfer", "one_point_lip", "two_point",
                                      "one_point_lip")
    out = np.array(out)
    d1 = np.abs(out[0] - out[1])
    d2 = np.abs(out[1] - out[2])
    assert np.all(d2 <= d1 + 1e-9)
    assert np.all(d2 < 1e-3 * (1 + np.abs(out[2])))


@pytest.mark.parametrize("eps0,theta0,expected", [
    (0.01, 0.01, ("free", "one_point_lip", "two_point")),
    (-0.01, 0.01, ("free", "one_point_lip_far", "two_point_reverse")),
])
def test_lip_first_when_tip_misses_chamfer(eps0, theta0, expected):
    res, _, p = run(eps0=eps0, theta0=theta0)
    assert res.configurations == expected
    assert not check_history(res, p)
    # first contact: the lip the peg leans toward touches the side face at height l_c > 0
    first = res.segments[1][1]
    assert first > 0


def test_a_converged_but_invalid_root_does_not_stop_the_run_as_wedged():
    """At the chamfer bottom of this random case Newton, started from the chamfer's tilt
    (-0.026 rad), converged to a line-contact root with normal forces 9096 / -8743 N; the run
    stopped 'wedged' there (helper audit), while the valid root at tilt 0 exists and the closed
    forms insert.  The other starting guesses are now tried on an invalid root too."""
    from rcc_opt.model.cases import evaluate_cases

    k = dict(r=5.458357, R=5.468357, chamfer_width=2.216045, chamfer_angle=0.998041, depth=30.0,
             mu=0.104728, Kx=178.687195, Kt=48987.132969, Lg=0.57164, eps0=1.857666,
             theta0=0.000646)
    ex = simulate_exact(**k, max_step=0.05)
    closed = evaluate_cases(**k)
    assert ex.stop_reason == "depth" and closed.success()[0]
    assert ex.peak_insertion_force == pytest.approx(float(closed.peak_insertion_force[0]), rel=2e-3)
    assert ex.peak_contact_force == pytest.approx(float(closed.peak_contact_force[0]), rel=2e-3)


def test_no_chamfer_is_modelled_with_a_chamfer_five_edge_radii_wide():
    """chamfer_width = 0 ("0 for no chamfer", README) needs the rounded edges' 4 rho: it raised
    ValueError in `verify` and after a whole design (the exact check).  It is run as a chamfer
    5 rho wide; a peg landing inside the clearance does not see the difference."""
    from rcc_opt.spec import parse_spec
    from rcc_opt.verify import verify_spec

    kw = dict(r=6.33603, R=6.35254, chamfer_angle=math.pi / 4, depth=20.0, mu=0.1, Kx=7.0,
              Kt=53000.0, Lg=45.0, eps0=0.0, theta0=0.001)
    zero, tiny = simulate_exact(chamfer_width=0.0, **kw), simulate_exact(chamfer_width=5e-5, **kw)
    assert zero.stop_reason == "depth" and zero.peak_contact_force == tiny.peak_contact_force
    raw = {"peg": {"diameter": "0.4989 in"},
           "hole": {"diameter": "0.5002 in", "chamfer_width": "0 mm", "chamfer_angle": "45 deg",
                    "depth": "42 mm"},
           "contact": {"friction": 0.1}, "errors": {"lateral": "0 mm", "angular": "0.1 deg"},
           "support": {"lateral_stiffness": "7 N/mm", "angular_stiffness": "53000 N*mm/rad",
                       "compliance_center": "45 mm"},
           "machine": {"max_insertion_force": "100 N"}}
    rows = verify_spec(parse_spec(raw))
    assert len(rows) == 3 and all(r["same_sequence"] for r in rows)
    assert max(r["peak_f_rel"] for r in rows) < 1e-3


@pytest.mark.parametrize("w,eps0,Lg", [(0.0, 0.5, 1.0), (1e-4, 0.5, 1.0), (1e-4, 1.4, 45.0),
                                       (0.01, 2.1, 45.0)])
def test_a_peg_landing_flat_beyond_the_chamfer_is_blocked(w, eps0, Lg):
    """theta0 = 0 and eps0' > w: the flat bottom face lands on the flat top surface, the
    chamfer missed (Whitney [51]).  The active-set search tried the near lip on the peg side
    before the top-edge contact, and its robust start (the peg translated until the lip
    touches) found that equilibrium down the hole, 0.48-2.08 mm from the peg's rest, with the
    relaxed spring suddenly loaded (0.8 N mm at eps0 = 0.5): the run went on free >
    one_point_lip > line to the hole depth.  A jump may not raise the springs' energy by more
    than the support's work (_Model.reachable): the peg now stays on the top, blocked."""
    res = simulate_exact(**{**BASE, "chamfer_width": w, "eps0": eps0, "theta0": 0.0, "Lg": Lg})
    assert res.stop_reason == "blocked" and not res.chamfer_crossed
    assert res.configurations == ("free", "blocked")
    h = res.history
    assert np.allclose(h["x_tip"], eps0, atol=1e-6)  # no jump across the top surface
    assert h["Fz"].max() < 1e-3  # only the first touch of the top, no spring load


def test_verify_agrees_on_a_missed_chamfer_and_labels_the_chamfer_floor():
    """The reproducer of the 'same seq: no' on a missed chamfer (design_paper parts, no chamfer,
    theta0 = 0): every case is blocked on both sides now.  A peg corner landing within the
    exact solver's 5e-5 mm chamfer floor, beyond the spec's chamfer of 0, still differs (the
    exact peg crosses the floored chamfer): that row says it is outside the exact solver's
    validity, the others have no note."""
    from rcc_opt.spec import parse_spec
    from rcc_opt.verify import verify_spec

    cR = (0.5002 - 0.4989) * 25.4 / 2
    cases = [{"lateral": f"{e} mm", "angular": f"{t} deg"}
             for e, t in ((0.2, 0), (0.5, 0), (1.4, 0), (-0.5, 0), (0.5, 0.1), (cR + 3e-5, 0))]
    raw = {"peg": {"diameter": "0.4989 in"},
           "hole": {"diameter": "0.5002 in", "chamfer_width": "0 mm", "chamfer_angle": "45 deg",
                    "depth": "42 mm"},
           "contact": {"friction": 0.1},
           "errors": {"lateral": "1.4 mm", "angular": "0.1 deg", "case": cases},
           "support": {"lateral_stiffness": "7 N/mm", "angular_stiffness": "53000 N*mm/rad",
                       "compliance_center": "1 mm"},
           "machine": {"max_insertion_force": "100 N"}}
    rows = verify_spec(parse_spec(raw))
    assert [r["sequence"] for r in rows[:5]] == ["blocked | blocked"] * 5
    assert all(r["same_sequence"] and r["exact_note"] is None for r in rows[:5])
    # both blocked: no peak to compare (the exact run's first touch is not a 100 % difference)
    assert all(r["peak_Fz_rel"] is None and r["peak_f_rel"] is None for r in rows[:5])
    band = rows[5]
    assert not band["same_sequence"] and band["sequence"].startswith("blocked | chamfer")
    assert band["exact_note"].startswith("outside the exact solver's validity")
    assert "5e-05 mm" in band["exact_note"] and "[51]" in band["exact_note"]


@pytest.mark.parametrize("p, stop, crossed", [
    # tilted, no chamfer, the corner beyond the clearance: ran to the depth at 327 N before
    (dict(r=6.336, R=6.411160815903108, chamfer_width=0.0, chamfer_angle=0.7800030970519755,
          mu=0.21248956681065248, Kx=247.90508018765314, Kt=6211.424657693493,
          Lg=41.341628228914104, eps0=0.275483394489326, theta0=-0.027479292655878833,
          depth=10.0), "blocked", False),
    # wedged on the chamfer (the closed forms: crossed, wedging [49]): called blocked before,
    # after a jump to an unreachable state
    (dict(r=6.336, R=6.345632052260141, chamfer_width=2.0, chamfer_angle=0.7970011768806486,
          mu=0.23274310239532103, Kx=34.51796229086845, Kt=13122.515032174495,
          Lg=51.730723076122516, eps0=-0.4648883589621091, theta0=-0.021109278737372894,
          depth=10.0), "wedged", True),
])
def test_jumps_the_peg_cannot_make_are_refused_with_a_tilt(p, stop, crossed):
    """Two cases of a review's random sweep where the old active-set search jumped to a state
    with more spring energy than the support's work supplies (_Model.reachable); both now end
    as the closed forms say."""
    from rcc_opt.model.cases import evaluate_cases

    res = simulate_exact(**p)
    assert res.stop_reason == stop and res.chamfer_crossed == crossed
    c = evaluate_cases(max_insertion_force=np.array([1e5]), **{k: np.array([v]) for k, v in p.items()})
    assert bool(c.chamfer_crossed[0]) == crossed
    if stop == "wedged":
        assert bool(c.wedging[0]) and bool(c.model_valid[0])


def test_the_chamfer_floor_note_only_where_the_exact_peg_crossed():
    """A review: the floor note was on rows both solvers call blocked (corner 6e-5 mm out,
    past the 5e-5 mm floor too).  It now needs the closed forms' blocked and the exact run's
    crossing; the rows are strict JSON (no NaN for the closed forms' missing peak)."""
    import json

    from rcc_opt.spec import parse_spec
    from rcc_opt.verify import verify_spec

    raw = {"peg": {"diameter": "0.4989 in"},
           "hole": {"diameter": "0.5002 in", "chamfer_width": "0 mm", "chamfer_angle": "45 deg",
                    "depth": "42 mm"},
           "contact": {"friction": 0.1},
           "errors": {"lateral": "1.4 mm", "angular": "0.1 deg",
                      "case": [{"lateral": "0.01657 mm", "angular": "0 deg"}]},
           "support": {"lateral_stiffness": "7 N/mm", "angular_stiffness": "53000 N*mm/rad",
                       "compliance_center": "1 mm"},
           "machine": {"max_insertion_force": "100 N"}}
    (row,) = verify_spec(parse_spec(raw))
    assert row["sequence"] == "blocked | blocked" and row["exact_note"] is None
    assert row["peak_f_closed_N"] is None and row["peak_f_rel"] is None
    json.dumps(row, allow_nan=False)

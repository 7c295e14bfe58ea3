"""Closed-form model: paper values, continuity, symmetry, limits, validity, backends.

Worked values are from ../shared/model/EQUATIONS.md ("Worked example", the paper's Draper 4B
experiment, Whitney 1982 sec. 6); tolerances are the precision those values are quoted to.
"""
import numpy as np
import pytest

from rcc_opt.model import configurations as cf
from rcc_opt.model import insertion as ins
from rcc_opt.model.cases import evaluate_cases, grid_states, history

R4B = dict(r=12.672 / 2, R=12.705 / 2, chamfer_width=2.0, chamfer_angle=np.radians(45), mu=0.1,
           Kx=7.0, Kt=53000.0)


def case(**kw):
    args = dict(R4B, depth=42.0, Lg=45.0, eps0=1.35, theta0=0.0)
    args.update(kw)
    return evaluate_cases(**args)


def frame(**kw):
    args = dict(R4B, Lg=45.0, eps0=1.35, theta0=0.0)
    args.update(kw)
    return ins.make_frame(**args)[0]


# ---------------------------------------------------------------- paper values

def test_worked_example_lg45():
    res = case()
    assert res.configurations(0) == ["chamfer", "one_point_lip", "two_point", "one_point_lip"]
    assert res.l2[0] == pytest.approx(5.83, abs=0.005)  # [23]
    assert res.l2p[0] == pytest.approx(39.6, abs=0.05)  # [24]
    assert res.lstar[0] == pytest.approx(10.3, abs=0.05)  # [82]
    assert res.peak_insertion_force[0] == pytest.approx(9.34, abs=0.005)  # [74] at s = eps0'
    assert res.peak_insertion_depth[0] == pytest.approx(0.0, abs=1e-12)
    assert res.peak_contact_force[0] == pytest.approx(20.4, abs=0.05)
    assert res.peak_contact_depth[0] == pytest.approx(10.42, abs=0.01)
    p = frame()
    assert ins.line_onset(p)[0] == pytest.approx(44.4, abs=0.05)
    two = cf.two_point(res.lstar[0], p)
    assert two["Fz"][0] == pytest.approx(3.22, abs=0.005)  # two-point peak F_z [78] at l*
    lip = cf.one_point_lip(res.l2[0], p)["Fz"][0]
    assert lip == pytest.approx(0.778, abs=0.0005)  # [75] at l2
    assert cf.two_point(res.l2[0], p)["Fz"][0] == pytest.approx(lip, rel=1e-9)
    assert not res.wedging[0] and res.chamfer_crossed[0]


def test_worked_example_lg1_line_contact():
    res = case(Lg=1.0)
    assert res.configurations(0) == ["chamfer", "one_point_lip", "line"]
    assert np.isnan(res.l2[0])
    assert res.segments.start[0, 2] == pytest.approx(0.37, abs=0.005)
    h = history(res, 0, np.array([5.0, 20.0, 41.0]))
    assert np.allclose(h["F_z"], 0.93, atol=0.005)
    assert np.allclose(h["theta"], 0.0)


def test_smaller_error_lg45():
    res = case(eps0=0.83)
    assert "two_point" in res.configurations(0)
    assert res.l2[0] > case().l2[0]  # smaller error, deeper two-point onset (Fig. 23 vs 20)
    assert res.peak_contact_force[0] < case().peak_contact_force[0]


@pytest.mark.parametrize("eps0, th0, Lg, sense", [
    (1.0, 0.0, 45.0, "two_point"), (1.0, 0.004, 45.0, "two_point"),
    (0.5, -0.01, 45.0, "two_point_reverse"), (0.8, -0.004, 5.0, "two_point_reverse")])
def test_lstar_eq82_is_the_two_point_maximum(eps0, th0, Lg, sense):
    """[82] for both senses of two-point contact: l* is the argmax of F_z over [l2, l2']."""
    res = case(theta0=th0, eps0=eps0, Lg=Lg)
    assert sense in res.configurations(0) and not np.isnan(res.l2[0])
    p = frame(theta0=th0, eps0=eps0, Lg=Lg)
    ls = np.linspace(res.l2[0], min(res.l2p[0], 42.0), 200001)
    two = cf.two_point if sense == "two_point" else cf.mirrored(cf.two_point)
    Fz = two(ls, p)["Fz"]
    assert 0 < np.argmax(Fz) < len(ls) - 1  # an interior maximum, not a clamped end
    assert ls[np.argmax(Fz)] == pytest.approx(res.lstar[0], abs=2e-3)


def test_wobble_wedging_angle_and_slope_values():
    """[15], [50], [54] for the 4B case (c = 0.033/12.705), numbers worked by hand."""
    p = frame()
    assert p.c[0] == pytest.approx(0.0025974, rel=1e-4)
    assert ins.wobble_limit(p.c)[0] == pytest.approx(0.072076, rel=1e-4)  # sqrt(2c)
    assert ins.wedging_angle(p.c, p.mu)[0] == pytest.approx(0.025974, rel=1e-4)  # c/mu
    assert ins.wedge_slope(p)[0] == pytest.approx(45 / (45**2 + 53000 / 7), rel=1e-12)
    assert ins.wedge_slope(p)[0] == pytest.approx(4.6893e-3, rel=1e-4)


def test_wobble_flag_follows_the_wobble_limit():
    """wobble_ok <=> |theta2| < sqrt(2c) [15]: random cases on both sides of 0.0721 rad."""
    rng = np.random.default_rng(0)
    N = 4000
    res = case(Lg=rng.uniform(0, 60, N), eps0=rng.uniform(0, 1.5, N), theta0=rng.uniform(-0.1, 0.1, N))
    th = np.abs(res.theta2)
    two = ~np.isnan(th)
    assert (th[two] > 0.0730).sum() > 100 and (th[two] < 0.0710).sum() > 100
    assert res.wobble_ok[two & (th > 0.0730)].sum() == 0
    assert res.wobble_ok[two & (th < 0.0710)].all() and res.wobble_ok[~two].all()


def test_frictionless_limit():
    """mu -> 0: no friction, no wedging; one- and two-point F_z vanish, the chamfer [74] F_z is
    K_x K_theta cos(a) eps0' / (D_d sin(a) - K_x L_g r cos(a)) (B = sin a, A = cos a at mu = 0),
    and the jamming angle tends to atan(r / L_g) [69]."""
    res = case(mu=1e-12, depth=40.0)
    p = res.frame
    assert res.configurations(0)[:2] == ["chamfer", "one_point_lip"] and not res.wedging[0]
    a, r, Lg, Kx, Kt = np.radians(45), 12.672 / 2, 45.0, 7.0, 53000.0
    eps0p = 1.35 - (12.705 - 12.672) / 2  # [5]: eps0' = eps0 - cR
    Dd = Kt + Kx * Lg**2  # [7]
    Fz_chamfer = Kx * Kt * np.cos(a) * eps0p / (Dd * np.sin(a) - Kx * Lg * r * np.cos(a))
    assert res.peak_insertion_force[0] == pytest.approx(Fz_chamfer, rel=1e-6)
    h = history(res, 0, np.array([1.0, 10.0, 30.0]))
    assert np.allclose(h["F_z"], 0.0, atol=1e-9)
    # and F_z vanishes because it is friction alone: on the walls F_z = mu (sum of the normal
    # forces) [75], [25'], with normal forces of newtons that do not vanish with mu (a wrong
    # factor on F_z, or f1 - f2 for f1 + f2, vanishes at mu = 1e-12 all the same)
    for mu in (1e-6, 0.2):
        hw = history(case(mu=mu, depth=40.0), 0)
        hw = hw[hw["configuration"].isin(["one_point_lip", "two_point"])]
        walls = hw[["f_near_lip", "f_near_tip", "f_far_lip", "f_far_tip"]].sum(axis=1)
        assert set(hw["configuration"]) == {"one_point_lip", "two_point"} and walls.min() > 1.0
        assert np.allclose(hw["F_z"], mu * walls, rtol=1e-9, atol=0)
    assert float(ins.jamming_angle(Lg, r, 1e-12)) == pytest.approx(np.arctan(r / Lg), rel=1e-9)


def test_peak_force_grows_as_the_clearance_closes():
    """Clearance -> 0 with the lateral error inside the chamfer: two-point contact comes
    earlier (l2 ~ cD, [14]) and the peak contact force grows without bound."""
    peaks = [case(R=12.672 / 2 + d, eps0=1.0, theta0=0.002).peak_contact_force[0]
             for d in (1e-3, 1e-4, 1e-5)]
    assert peaks[0] < peaks[1] < peaks[2] and peaks[2] > 50 * peaks[0]


def test_eq83_and_approximations_limits():
    p = frame(Lg=0.1 * 12.672 / 2, theta0=0.01)  # L_g = mu r
    assert ins.lstar_eq83(p)[0] == pytest.approx(ins.lstar_eq82(p)[0], rel=1e-12)
    # K_theta >> K_x L_g^2 and K_theta theta0 >> mu K_x eps0'' r: [25], [26], [84]
    p = frame(Lg=0.5, theta0=0.01, Kt=5e6, eps0=0.5)  # and L_g theta0 << eps0'' for [26]
    l2, l2p = ins.lip_roots(p)
    assert l2[0] == pytest.approx(ins.l2_approx(p)[0], rel=0.02)
    assert l2p[0] == pytest.approx(ins.l2p_approx(p)[0], rel=0.02)
    assert ins.lstar_eq82(p)[0] == pytest.approx(ins.lstar_approx(p)[0], rel=0.02)


def test_jamming_angle_paper_example():
    # [69]: mu = 0.2, beta = 10 l/r + mu at lambda = 1 (l = mu d) -> tan(phi) = 5/19, 14.74 deg
    r, mu = 6.35, 0.2
    l = mu * 2 * r
    beta = 10 * l / r + mu
    phi = ins.jamming_angle(beta * r, r, mu)
    assert np.degrees(phi) == pytest.approx(14.74, abs=0.005)
    # L_g = mu r ... 3 mu r: the force line meets the vertical sides, tan(phi) = 1/mu [61]
    assert np.tan(ins.jamming_angle(np.array([1.0, 2.0, 3.0]) * mu * r, r, mu)) == \
        pytest.approx(1 / mu)
    # compliance centre at the tip: the other branch of [60]'s +-, tan(phi) = 1/(2 mu) (the
    # horizontal line M = 0 leaves the parallelogram before its vertical sides); it had been 1/mu
    assert np.degrees(ins.jamming_angle(0.0, r, mu)) == pytest.approx(68.20, abs=0.005)


def test_jamming_angle_is_where_the_force_line_leaves_the_parallelogram():
    """Brute force over the jamming diagram (Fig. 11): march along the line M/(r F_z) =
    -beta F_x/F_z [59] from the origin until it leaves |y + mu (1 + lam) x| <= lam, |x| <= 1/mu."""
    rng = np.random.default_rng(4)
    for _ in range(300):
        mu, lam, beta = rng.uniform(0.05, 0.6), rng.uniform(0.2, 1.0), rng.uniform(0.0, 3.0)
        x = np.linspace(0, 1 / mu, 200001)
        inside = (np.abs(-beta * x + mu * (1 + lam) * x) <= lam) & (x <= 1 / mu)
        x_exit = x[np.argmin(inside)] if not inside.all() else 1 / mu
        t = np.tan(ins.jamming_angle(beta * 5.0, 5.0, mu, lam))
        assert t == pytest.approx(x_exit, abs=2 / mu / 200000), (mu, lam, beta)


def test_two_point_forces_lie_on_the_jamming_parallelogram():
    """[46]: in equilibrium sliding, M/(r F_z) + mu (1 + lambda) F_x/F_z = lambda."""
    p = frame()
    ls = np.linspace(6.0, 39.0, 50)
    s = cf.two_point(ls, p)
    lam = ls / (2 * p.r * p.mu)  # [29]
    lhs = s["M"] / (p.r * s["Fz"]) + p.mu * (1 + lam) * s["Fx"] / s["Fz"]
    assert np.allclose(lhs, lam, rtol=1e-10)
    assert np.all(np.abs(s["Fx"] / s["Fz"]) <= 1 / p.mu)  # [56]


# ---------------------------------------------------------------- continuity

def _transition_jumps(res, i):
    """Relative jumps of F_z, theta, F_x, M at every transition after the chamfer."""
    seg = res.segments
    out = []
    for k in range(1, ins.MAX_SEGMENTS):
        c0, c1 = seg.code[i, k - 1], seg.code[i, k]
        if c1 < 0:
            break
        if c0 == cf.CHAMFER:
            continue  # the documented jump at the chamfer bottom (EQUATIONS.md, [12])
        l = seg.start[i, k]
        rows = np.array([i, i])
        st = ins.evaluate_codes(np.array([c0, c1]), np.array([l, l]), res.frame, rows)
        scale = max(abs(st["Fz"]).max(), 1e-9)
        for key, sc in (("Fz", scale), ("Fx", scale / res.frame.mu[i]), ("M", None), ("theta", None)):
            a, b = st[key]
            ref = sc if sc is not None else max(abs(a), abs(b), 1e-12)
            out.append((cf.NAMES[int(c0)], cf.NAMES[int(c1)], key, abs(a - b) / ref))
    return out


@pytest.mark.parametrize("eps0,theta0,Lg", [
    (1.35, 0.0, 45.0), (1.35, 0.0, 1.0), (0.9, 0.004, 30.0), (0.5, -0.01, 45.0), (0.5, -0.004, 0.3),
    (0.01, 0.003, 20.0), (0.0, -0.003, 20.0), (1.2, -0.002, 10.0), (0.3, 0.01, 0.5)])
def test_continuity_at_phase_boundaries(eps0, theta0, Lg):
    res = case(eps0=eps0, theta0=theta0, Lg=Lg, depth=80.0)
    jumps = _transition_jumps(res, 0)
    assert jumps, res.configurations(0)
    for a, b, key, j in jumps:
        assert j < 1e-6, (a, b, key, j, res.configurations(0))


def test_fz_is_max_of_one_and_two_point():
    p = frame()
    res = case()
    ls = np.linspace(res.l2[0], res.l2p[0], 302)[1:-1]
    one = cf.one_point_lip(ls, p)["Fz"]
    two = cf.two_point(ls, p)["Fz"]
    assert np.all(two >= one - 1e-9)
    h = history(res, 0, ls)
    assert np.allclose(h["F_z"], np.maximum(one, two))


def test_chamfer_bottom_jump_is_the_documented_one():
    """At l = 0 the chamfer formula [74] gives way to one-point [75]: theta jumps from [7] at
    s = eps0' to theta1 [12]; the jump vanishes as the chamfer becomes a wall (A/B -> mu)."""
    p = frame()
    ch = cf.chamfer(np.array([0.0]), p)
    lip = cf.one_point_lip(np.array([0.0]), p)
    assert lip["theta"][0] == pytest.approx(cf.tip_tilt(p)[0], rel=1e-12)
    assert ch["Fz"][0] > 5 * lip["Fz"][0]
    steep = frame(chamfer_angle=np.radians(89.9999))
    ch, lip = cf.chamfer(np.array([0.0]), steep), cf.one_point_lip(np.array([0.0]), steep)
    assert ch["Fz"][0] == pytest.approx(lip["Fz"][0], rel=1e-4)
    assert ch["theta"][0] == pytest.approx(lip["theta"][0], rel=1e-4)


# ---------------------------------------------------------------- symmetry, sign families

def test_mirror_symmetry():
    """(eps0, theta0) and (-eps0, -theta0) share one mirror-normalised frame (make_frame), so
    this checks the sign flips of the outputs (theta2, history); whether the mirrored physics
    is right is checked against the exact solver, which models both walls
    (test_exact_vs_closed.py::test_mirrored_errors_against_the_exact_solver)."""
    rng = np.random.default_rng(3)
    N = 400
    e, t = rng.uniform(-1.5, 1.5, N), rng.uniform(-0.01, 0.01, N)
    Lg = rng.uniform(0, 60, N)
    a = case(eps0=e, theta0=t, Lg=Lg)
    b = case(eps0=-e, theta0=-t, Lg=Lg)
    for i in range(N):
        assert a.configurations(i) == b.configurations(i)
    for f in ("peak_insertion_force", "peak_contact_force", "l2", "l2p", "lstar"):
        assert np.allclose(getattr(a, f), getattr(b, f), equal_nan=True)
    assert np.allclose(a.theta2, -b.theta2, equal_nan=True)
    ha, hb = history(a, 5), history(b, 5)
    assert np.allclose(ha["F_z"], hb["F_z"]) and np.allclose(ha["theta"], -hb["theta"])
    assert np.allclose(ha["F_x"], -hb["F_x"]) and np.allclose(ha["M"], -hb["M"])


def test_every_state_is_a_valid_contact_state():
    """Independent check of the sequencer: inside every segment all contact forces are >= 0 and
    no contact penetrates (small-angle gaps), over random cases of every sign family."""
    rng = np.random.default_rng(0)
    N = 3000
    r = 6.336
    c = 10 ** rng.uniform(-3.5, -1.7, N)
    res = evaluate_cases(r=r, R=r / (1 - c), chamfer_width=2.0,
                         chamfer_angle=np.radians(rng.uniform(30, 60, N)), depth=40.0,
                         mu=rng.uniform(0.05, 0.4, N), Kx=10 ** rng.uniform(0, 2, N),
                         Kt=10 ** rng.uniform(3, 6, N), Lg=rng.uniform(0, 80, N),
                         eps0=rng.uniform(-1.5, 1.5, N), theta0=rng.uniform(-0.03, 0.03, N))
    seen = set()
    p = res.frame
    depths = np.linspace(0.0, 40.0, 801)[1:]
    st = grid_states(res, depths)
    scale = np.maximum(np.abs(st["Fz"]).max(axis=1, keepdims=True) / p.mu[:, None], 1e-9)
    fmin = np.min(np.stack([st[k] for k in cf.FORCE_KEYS]), axis=0)
    gn = p.cR[:, None] - st["x_tip"] - np.maximum(0, depths * st["theta"])
    gf = p.cR[:, None] + st["x_tip"] + np.minimum(0, depths * st["theta"])
    ok = res.chamfer_crossed[:, None]
    assert np.all((fmin >= -1e-8 * scale) | ~ok)
    assert np.all((gn >= -1e-9 * p.cR[:, None]) | ~ok)
    assert np.all((gf >= -1e-9 * p.cR[:, None]) | ~ok)
    for i in range(N):
        seen.update(res.configurations(i))
    assert {"chamfer", "one_point_lip", "one_point_tip", "line", "two_point", "two_point_reverse",
            "one_point_lip_far", "line_far", "free", "blocked"} <= seen
    assert res.segments.complete.all()


def test_opposed_case_is_not_the_aligned_formula():
    """eps0 > 0, theta0 < 0 with a far compliance centre: the tip corner rides the wall and the
    reverse two-point contact follows.  The aligned (paper) formulas applied here give contact
    forces several times too low or negative: the sequencer never uses them."""
    res = case(eps0=0.5, theta0=-0.01, Lg=45.0)
    names = res.configurations(0)
    assert names[:3] == ["chamfer", "one_point_tip", "two_point_reverse"]
    p = frame(eps0=0.5, theta0=-0.01)
    ls = np.linspace(res.l2[0], 42.0, 401)[1:]
    aligned = cf.two_point(ls, p)
    assert np.min(aligned["f_far_tip"]) < 0 or np.max(aligned["Fz"]) < res.peak_insertion_force[0] / 3
    h = history(res, 0, ls)
    assert (h["configuration"] == "two_point_reverse").all()
    assert h[["f_far_lip", "f_near_tip"]].min().min() >= -1e-9


def test_tip_misses_chamfer():
    cR = R4B["R"] - R4B["r"]
    res = case(eps0=0.5 * cR, theta0=0.002)
    assert res.configurations(0)[:2] == ["free", "one_point_lip"]
    assert res.segments.start[0, 1] == pytest.approx(0.5 * cR / 0.002, rel=1e-12)
    res = case(eps0=0.5 * cR, theta0=-0.002)
    assert res.configurations(0)[:2] == ["free", "one_point_lip_far"]
    assert res.segments.start[0, 1] == pytest.approx(1.5 * cR / 0.002, rel=1e-12)
    res = case(eps0=0.5 * cR, theta0=0.0)
    assert res.configurations(0) == ["free"]
    assert res.peak_insertion_force[0] == 0.0 and res.peak_contact_force[0] == 0.0


def test_chamfer_not_crossed_and_locking_chamfer():
    res = case(eps0=2.5)
    assert not res.chamfer_crossed[0] and res.configurations(0) == ["blocked"]
    res = case(mu=1.1)  # tan(45 deg) < mu: the chamfer locks, B < 0 [5]
    assert not res.chamfer_crossed[0]


def test_wedging_criteria():
    # theta0 large and L_g small: two-point contact very early, shallower than mu d [49]
    res = case(eps0=0.3, theta0=0.03, Lg=1.0)
    assert res.l2[0] < 0.1 * 12.672
    assert res.wedging[0]
    assert not case().wedging[0]
    # the cone test tends to the paper's l2 < mu D as theta2 -> 0
    from rcc_opt.model.cases import cone_wedge
    D, mu = 12.7, 0.1
    assert cone_wedge(0.99 * mu * D, 0.0, D, mu) and not cone_wedge(1.01 * mu * D, 0.0, D, mu)
    assert not cone_wedge(0.99 * mu * D, 0.01, D, mu)  # the tilted lip normal narrows it


def test_jamming_against_machine_force():
    res = evaluate_cases(**dict(R4B, depth=42.0, Lg=45.0, eps0=1.35, theta0=0.0),
                         max_insertion_force=np.array([5.0, 50.0]))
    assert list(res.jamming) == [True, False]
    h = history(res, 0)
    assert h["jamming_margin"].min() == pytest.approx(5.0 - 9.3406, abs=1e-3)


def test_casadi_backend_agrees_with_numpy():
    ca = pytest.importorskip("casadi")
    vals = dict(r=6.336, R=6.3525, w=2.0, alpha=0.785, mu=0.1, Kx=7.0, Kt=53000.0, Lg=45.0,
                e=1.35, th0=0.002)
    sym = {k: ca.SX.sym(k) for k in ("Kx", "Kt", "Lg")}
    l = ca.SX.sym("l")
    pn = cf.Frame(**vals)
    ps = cf.Frame(**{**vals, **sym})
    for code in (cf.CHAMFER, cf.LIP, cf.TIP, cf.LINE, cf.TWO, cf.TWO_REV, cf.LIP_FAR):
        ls = -0.5 if code == cf.CHAMFER else 12.0
        s = cf.evaluate(code, l, ps)
        f = ca.Function("f", [l, sym["Kx"], sym["Kt"], sym["Lg"]], [s["Fz"], s["theta"], s["f_near_lip"]])
        out = [float(v) for v in f(ls, 7.0, 53000.0, 45.0)]
        n = cf.evaluate(code, ls, pn)
        assert out == pytest.approx([float(n["Fz"]), float(n["theta"]), float(n["f_near_lip"])], rel=1e-12)


def _random_cases(rng, N):
    r = 6.0
    c = 10 ** rng.uniform(-3.5, -1.7, N)
    return dict(r=r, R=r / (1 - c), chamfer_width=rng.uniform(0.2, 2, N),
                chamfer_angle=np.radians(rng.uniform(30, 60, N)), depth=40.0,
                mu=rng.uniform(0.05, 0.4, N), Kx=10 ** rng.uniform(0, 2, N),
                Kt=10 ** rng.uniform(3, 6, N), Lg=rng.uniform(0, 80, N))


def _agrees_with_a_side(exact, sides):
    """Peaks of the degenerate cases equal those of at least one neighbour (both when the
    neighbours agree with each other)."""
    for f in ("peak_contact_force", "peak_insertion_force"):
        x = getattr(exact, f)
        near = [getattr(s, f) for s in sides]
        ok = np.zeros(x.shape, bool)
        for y in near:
            ok |= np.isclose(x, y, rtol=1e-4) | (np.isnan(x) & np.isnan(y))
        assert ok.all(), (f, np.flatnonzero(~ok)[:5])


def test_tilt_exactly_zero_at_the_chamfer_bottom_is_continuous():
    """theta1 [12] = 0 exactly (theta0 chosen so) in 4000 random cases: the peaks equal those
    at theta1 = +-1e-9.  Before, the line state at l = 0 divided its lip force by zero
    (4.7e286 N); the lip state skipped its line onset at l = 0 (peaks up to 4.7x high)."""
    from rcc_opt.model.configurations import tip_tilt

    rng = np.random.default_rng(11)
    kw = _random_cases(rng, 4000)
    kw["eps0"] = (kw["R"] - kw["r"]) + rng.uniform(0.05, 0.9, 4000) * kw["chamfer_width"]
    fk = {k: v for k, v in kw.items() if k != "depth"}
    g = tip_tilt(ins.make_frame(**fk, theta0=0.0)[0])  # theta1 = theta0 + g
    th1 = tip_tilt(ins.make_frame(**fk, theta0=-g)[0])
    assert (th1 == 0).mean() > 0.5  # most draws hit theta1 = 0 exactly in floating point
    keep = th1 == 0
    kw = {k: (v[keep] if np.ndim(v) else v) for k, v in kw.items()}
    g = g[keep]
    exact = evaluate_cases(**kw, theta0=-g)
    _agrees_with_a_side(exact, [evaluate_cases(**kw, theta0=-g + d) for d in (-1e-9, 1e-9)])


def test_lateral_error_equal_to_the_radial_clearance_is_continuous():
    """|eps0| = cR exactly in 4000 random cases (both signs of eps0 and theta0): the near tip
    grazes its wall from the start, so the first contact (the near lip at l = 0, or two-point
    where the far lip is reached, if that interval has length) begins at the entry depth.
    Before, that root was skipped: 'free' and 0 N in about half of such cases."""
    rng = np.random.default_rng(5)
    N = 4000
    kw = _random_cases(rng, N)
    kw["theta0"] = rng.uniform(-0.03, 0.03, N)
    cR = kw["R"] - kw["r"]
    sgn = np.where(rng.uniform(size=N) < 0.5, -1.0, 1.0)
    exact = evaluate_cases(**kw, eps0=sgn * cR)
    _agrees_with_a_side(exact, [evaluate_cases(**kw, eps0=sgn * cR * (1 + f)) for f in (-1e-7, 1e-7)])


MIRRORED_TRANSITION_CASES = [
    # (parameters beyond R4B, transitions that must occur): the far-side (mirrored) boundaries
    (dict(eps0=-0.01, theta0=0.003, Lg=0.5),
     {("free", "one_point_lip_far"), ("one_point_lip_far", "two_point_reverse")}),
    (dict(r=6.336, R=6.4279, chamfer_angle=0.7184, mu=0.1079, Kx=64.2, Kt=345.8, Lg=60.44,
          eps0=0.4508, theta0=-0.0454),
     {("one_point_tip", "two_point_reverse"), ("two_point_reverse", "one_point_lip_far"),
      ("one_point_lip_far", "line_far")}),
    (dict(r=6.336, R=6.339531351, chamfer_angle=0.9763033, mu=0.4806642, Kx=98.49008,
          Kt=141.41008, Lg=11.0595178, eps0=-0.3982201, theta0=0.0437624),
     {("one_point_lip_far", "free")}),  # a lip release, on the far side
]


@pytest.mark.parametrize("kw, must", MIRRORED_TRANSITION_CASES)
def test_continuity_at_mirrored_phase_boundaries(kw, must):
    """The far-side transitions, lip release included: theta, F_z, F_x and M are continuous,
    measured against the case's own scale (peak force, largest |M|, largest |theta|) since
    several of them start from zero (a contact that begins carries no force)."""
    res = case(depth=80.0, **kw)
    names = res.configurations(0)
    assert must <= set(zip(names, names[1:])), names
    h = history(res, 0)
    scale = {"Fz": np.abs(h["F_z"]).max(), "Fx": np.abs(h["F_x"]).max(),
             "M": np.abs(h["M"]).max(), "theta": np.abs(h["theta"]).max()}
    seg = res.segments
    for k in range(1, ins.MAX_SEGMENTS):
        c0, c1 = seg.code[0, k - 1], seg.code[0, k]
        if c1 < 0:
            break
        if c0 == cf.CHAMFER:
            continue  # the documented jump at the chamfer bottom
        l = seg.start[0, k]
        st = ins.evaluate_codes(np.array([c0, c1]), np.array([l, l]), res.frame, np.array([0, 0]))
        for key, sc in scale.items():
            assert abs(st[key][0] - st[key][1]) <= 1e-9 * sc, (cf.NAMES[c0], cf.NAMES[c1], key)


def test_codes_in_gives_the_distinct_codes_np_unique_gives():
    rng = np.random.default_rng(0)
    for n in (0, 1, 7, 500):
        for hi in (1, 5, 12):
            c = rng.integers(-1, hi, size=n)
            assert ins.codes_in(c) == np.unique(c).tolist()
    assert ins.codes_in(np.full((3, 4), -1)) == [-1]
    assert ins.codes_in(np.array([127, 3], dtype=np.int8)) == [3, 127]  # no int8 overflow
    assert ins.codes_in(np.array([1.5, 2.5])) == [1.5, 2.5]  # not integers: np.unique's values


# --- the fast symbolic scalars of the NLP's graph building (rcc_opt/model/backend.py) -------

def test_sym_builds_the_graph_casadis_operators_build():
    """Every operation Sym provides gives the expression CasADi's own operators give (reflected
    operands, numpy scalars, comparisons written as CasADi writes them, the xp functions)."""
    import casadi as ca

    from rcc_opt.model.backend import Sym, sym, unwrap, xp

    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    fa, fb = sym(a), sym(b)
    X, C = xp(fa), xp(a)
    assert X is not C and xp(1.0) is not X

    def build(x, y, M):
        return [x + y, 2.0 + x, x + 2, x - y, 3.0 - x, x - np.float64(0.5), x * y, 0.0 * x,
                np.float64(4.0) * x, x / y, 1.0 / x, x / 2, x**2, x**0.5, y**3, -x,
                x < y, x <= 1.0, x > y, x >= 0.5, 2.0 > x, M.sqrt(x), M.sin(x), M.cos(x),
                M.tan(x), M.arctan(x), M.abs(x), M.sign(x), M.fmin(x, y), M.fmax(x, 1e-12),
                M.fmin(0.3, x), M.where(M.abs(x) > 1e-300, x, 1e-300), M.where(x < y, 1.0, y),
                M.cos(0.3) * y + M.sqrt(2.0)]

    fast = [unwrap(e) for e in build(fa, fb, X)]
    slow = build(a, b, C)
    assert all(type(e) is ca.SX for e in fast)
    for e, ref in zip(fast, slow):
        f = ca.Function("f", [a, b], [e])
        g = ca.Function("f", [a, b], [ref])
        assert f.serialize() == g.serialize(), (e, ref)
    with pytest.raises(TypeError, match="truth value"):
        bool(fa > fb)
    with pytest.raises(TypeError, match="no == or !="):
        fa == fb  # noqa: B015
    with pytest.raises(TypeError, match="no == or !="):
        fa != 1.0  # noqa: B015
    assert isinstance(np.float64(2.0) * fa, Sym)  # numpy defers (__array_ufunc__ = None)


def test_template_graphs_built_fast_equal_the_operator_built_ones():
    """The NLP's template functions (rcc_opt.design.nlp.build_template) are the same with Sym
    scalars as with CasADi's operators, serialised byte for byte, for the templates of every
    problems/ design spec at the corners of its support bounds and the bound midpoint."""
    from pathlib import Path

    from rcc_opt.design import nlp
    from rcc_opt.design.problem import build_problem
    from rcc_opt.design.screen import midpoint, support_grid
    from rcc_opt.spec import load_spec

    n = 0
    for path in sorted((Path(__file__).resolve().parents[1] / "problems").glob("design_*.toml")):
        pb = build_problem(load_spec(path))
        grid = support_grid(pb, 2)
        supports = [midpoint(pb)] + [{v: float(grid[v][i]) for v in grid}
                                     for i in range(len(grid["Kx"]))]
        tpls = {t for x in supports for t in nlp.identify_templates(pb, x, pb.corner_scenarios())}
        for t in tpls:
            fast, names = nlp.build_template(pb, t, fast=True)
            slow, names_slow = nlp.build_template(pb, t, fast=False)
            assert fast.serialize() == slow.serialize() and names == names_slow, (path.stem, t)
            n += 1
    assert n >= 40


def _end_tilt(p, seg) -> np.ndarray:
    """Largest |theta| at the start and end of every configuration, evaluated anew (the
    reference for Peaks.end_tilt)."""
    out = np.zeros(seg.code.shape[0])
    for k in range(seg.code.shape[1]):
        ck = seg.code[:, k]
        rows = np.flatnonzero((ck >= 0) & (ck != cf.BLOCKED))
        for l in (seg.start[rows, k], seg.end[rows, k]):
            if rows.size:
                th = ins.evaluate_codes(ck[rows], l, p, rows)["theta"]
                out[rows] = np.fmax(out[rows], np.abs(th))
    return out


def test_max_tilt_of_the_configuration_ends_decides_the_tilt_test_of_the_dense_history():
    """max_tilt (the configurations' ends) against |theta| on a dense depth grid, chamfer phase
    included, at |theta0| <= 0.03 rad (the error boxes of problems/ are 0.1-0.6 deg): below
    theta_m at the ends, below it everywhere (an interior one-point peak may exceed the ends,
    but under cD/l).  Larger initial tilts have rare counterexamples (the tilt note in
    rcc_opt/model/cases.py); random cases of every sign family, supports down to a soft K_theta."""
    from rcc_opt.model.cases import default_depths

    rng = np.random.default_rng(21)
    N = 600
    kw = _random_cases(rng, N)
    kw["Kt"] = 10 ** rng.uniform(1.5, 6, N)
    res = evaluate_cases(**kw, eps0=rng.uniform(-1.5, 1.5, N), theta0=rng.uniform(-0.03, 0.03, N))
    p = res.frame
    theta_m = ins.wobble_limit(p.c)
    assert np.array_equal(_end_tilt(p, res.segments), res.max_tilt)  # the peaks' by-product
    low = 0
    for i in range(N):
        if not res.chamfer_crossed[i]:
            continue
        h = history(res, i, default_depths(res, i, 1201))
        dense = float(np.nanmax(np.abs(h["theta"])))
        if res.max_tilt[i] < theta_m[i]:
            low += 1
            assert dense < theta_m[i], i
            assert dense >= res.max_tilt[i] * (1 - 1e-12), i  # the ends are in the history
        else:
            assert not res.model_valid[i]
    assert 200 < low < N  # both kinds drawn
    assert (~res.model_valid & (res.max_tilt >= theta_m)).sum() > 20


def test_a_tilt_beyond_the_wobble_limit_makes_the_model_invalid():
    """K_x = 7 N/mm, K_theta = 50 N mm/rad, L_g = 1 mm (helper audit): the closed forms tilt the
    peg by -16.6 rad at the chamfer bottom and passed every success test, while the exact
    solver wedges; a corner of the built-in design box (K_x = 100, K_theta = 5000, L_g 0-2 mm)
    tilts 0.2 rad against theta_m = 0.072 rad.  Both are now outside the model's validity."""
    r, R = 0.4989 * 25.4 / 2, 0.5002 * 25.4 / 2
    kw = dict(r=r, R=R, chamfer_width=2.0, chamfer_angle=np.pi / 4, depth=42.0, mu=0.1,
              max_insertion_force=100.0)
    soft = evaluate_cases(**{**kw, "max_insertion_force": 1000.0}, Kx=7, Kt=50, Lg=1, eps0=1.0,
                          theta0=0.002)  # peak F_z 150.7 N
    assert soft.max_tilt[0] == pytest.approx(16.63, abs=0.01)
    assert soft.chamfer_crossed[0] and not soft.wedging[0] and not soft.jamming[0]
    assert not soft.model_valid[0] and not soft.success()[0]
    corner = evaluate_cases(**kw, Kx=100, Kt=5000, Lg=np.array([0.0, 1.0, 2.0]), eps0=1.35,
                            theta0=0.0)
    assert np.all(corner.max_tilt > 0.19) and not corner.model_valid.any()
    paper = evaluate_cases(**kw, Kx=7, Kt=53000, Lg=45, eps0=1.35, theta0=0.0)  # Draper 4B
    assert paper.model_valid[0] and paper.max_tilt[0] < 0.1 * ins.wobble_limit(paper.frame.c[0])

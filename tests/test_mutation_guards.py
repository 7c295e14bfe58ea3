"""Guards found by mutation testing of the closed-form model and the design problem.

65 single mutants (a sign, a factor, a swapped term, a boundary condition) of rcc_opt/model,
rcc_opt/exact.py and rcc_opt/design/problem.py were run against the suite: 14 survived, 4 of
them equivalent.  Each test here kills at least one mutant the rest of the suite let through.
The expected values are written here from ../shared/model/EQUATIONS.md (statics [5]-[8],
[6b], [9]-[11], [75]-[78], [25']-[27'], the success conditions [14], [49]-[52], the
friction-cone wedging test, the phase boundaries), not taken from the model's own output:
where a test needs a configuration's depth interval it takes it from the sequencer, whose
boundaries the continuity and exact-solver tests check, and evaluates the forces itself.
"""
import numpy as np
import pytest
from specs import PAPER_BOUNDS

from rcc_opt.model.cases import evaluate_cases, grid_states

R4B = dict(r=12.672 / 2, R=12.705 / 2, chamfer_width=2.0, chamfer_angle=np.radians(45), mu=0.1,
           Kx=7.0, Kt=53000.0)
CR = R4B["R"] - R4B["r"]  # radial clearance cR [4]


def case(**kw):
    args = dict(R4B, depth=42.0, Lg=45.0, eps0=1.35, theta0=0.0)
    args.update(kw)
    return evaluate_cases(**args)


# ------------------------------------------------------------------ statics of every state

# Each contact of EQUATIONS.md, in the mirror-normalised frame: (force key, lateral and axial
# component per unit normal force, lateral offset of the contact from the peg axis, True if
# it sits at the lip height l, else at the tip).  Chamfer [5]: lateral -B, axial A at the
# near corner; wall contacts: normal +-1, friction mu up (opposing the downward slide).
def _contacts(A, B, mu, r):
    return [("f_chamfer", -B, A, r, False), ("f_near_lip", -1.0, mu, r, True),
            ("f_near_tip", -1.0, mu, r, False), ("f_far_lip", 1.0, mu, -r, True),
            ("f_far_tip", 1.0, mu, -r, False)]


def test_every_state_satisfies_the_support_balance_and_its_contact_statics():
    """At every depth of random cases of every sign family, chamfer phase included:
    the support law [6b] F_x = -K_x u, M = K_x L_g u - K_theta (theta - theta0) with
    u = U0 - U, U = x_tip + L_g theta [1]; and F_x, F_z, M equal the resultant of the contact
    forces (normal + Coulomb friction, moment about the tip: lateral force f at height h gives
    -f h, axial force f at lateral offset x gives f x); every loaded contact lies on its
    surface: the chamfer face x_tip = cR - l / tan(alpha) [2], the near / far wall at the tip
    x_tip = +-cR, the lip on the side x_tip = +-cR - l theta [9].
    Kills: chamfer M with B for A, chamfer f_N with A for B, chamfer u [8] with A for B,
    chamfer x_tip = eps0 + s, lip x_tip = cR + l theta."""
    rng = np.random.default_rng(7)
    N = 1500
    r = 6.336
    c = 10 ** rng.uniform(-3.5, -1.7, N)
    alpha = np.radians(rng.uniform(30, 60, N))
    mu = rng.uniform(0.05, 0.4, N)
    res = evaluate_cases(r=r, R=r / (1 - c), chamfer_width=2.0, chamfer_angle=alpha, depth=40.0,
                         mu=mu, Kx=10 ** rng.uniform(0, 2, N), Kt=10 ** rng.uniform(3, 6, N),
                         Lg=rng.uniform(0, 80, N), eps0=rng.uniform(-1.5, 1.5, N),
                         theta0=rng.uniform(-0.03, 0.03, N))
    keep = res.chamfer_crossed & res.model_valid
    p = res.frame
    depths = np.concatenate([np.linspace(-2.0, 0.0, 81), np.linspace(0.0, 40.0, 401)[1:]])
    st = grid_states(res, depths)
    col = lambda v: np.asarray(v)[:, None]  # noqa: E731
    Kx, Kt, Lg, e, th0 = (col(getattr(p, k)) for k in ("Kx", "Kt", "Lg", "e", "th0"))
    cR = col(p.R - p.r)
    A = np.cos(col(alpha)) + col(mu) * np.sin(col(alpha))  # [5]
    B = np.sin(col(alpha)) - col(mu) * np.cos(col(alpha))
    l = depths[None, :]
    th, x_tip, u = st["theta"], st["x_tip"], st["u"]
    U0 = e + Lg * th0  # [1]
    Fscale = np.maximum(np.abs(st["Fz"]).max(axis=1, keepdims=True) / col(mu), 1e-6)
    Mscale = Fscale * (Lg + 6.4 + 40.0)

    def close(a, b, scale):
        return (np.abs(a - b) <= 1e-8 * scale)[keep].all()

    assert close(u, U0 - (x_tip + Lg * th), cR + np.abs(e) + 1e-3)  # [1]
    assert close(st["Fx"], -Kx * u, Fscale)  # [6b]
    assert close(st["M"], Kx * Lg * u - Kt * (th - th0), Mscale)  # [6b]
    Fx = Fz = M = 0.0
    for key, lat, ax, x, at_lip in _contacts(A, B, col(mu), r):
        f = st[key]
        h = l if at_lip else 0.0
        Fx, Fz, M = Fx + f * lat, Fz + f * ax, M + f * (-lat * h + ax * x)
    assert close(st["Fx"], Fx, Fscale)
    assert close(st["Fz"], Fz, Fscale)
    assert close(st["M"], M, Mscale)
    # every loaded contact on its surface (small angles, as the closed forms)
    loaded = lambda k: (st[k] > 1e-9 * Fscale) & keep[:, None]  # noqa: E731
    on = {"f_chamfer": cR - l / np.tan(col(alpha)), "f_near_tip": cR, "f_far_tip": -cR,
          "f_near_lip": cR - l * th, "f_far_lip": -cR - l * th}
    seen = 0
    for k, x_expected in on.items():
        m = loaded(k)
        seen += m.sum()
        gap = np.abs(np.broadcast_to(x_expected, x_tip.shape) - x_tip)[m]
        assert np.all(gap <= 1e-9 + 1e-9 * np.abs(x_tip)[m]), k
    assert loaded("f_chamfer").sum() > 1000 and seen > 100000


# ------------------------------------------------------------------ chamfer crossing

def test_first_chamfer_contact_is_at_vertical_travel_zero_and_unloaded():
    """[2]: the chamfer phase spans vertical travel z in [0, eps0' tan(alpha)], i.e. l from
    -eps0' tan(alpha) to 0, and the contact begins with zero force (continuity with the free
    approach).  At alpha = 30 deg, not 45 deg, so that tan(alpha) != 1/tan(alpha).
    Kills: first contact at -eps0' / tan(alpha)."""
    alpha = np.radians(30.0)
    eps0 = 1.0
    res = case(chamfer_angle=alpha, eps0=eps0)
    assert res.configurations(0)[0] == "chamfer"
    l0 = -(eps0 - CR) * np.tan(alpha)
    assert res.segments.start[0, 0] == pytest.approx(l0, rel=1e-12)
    st = grid_states(res, np.array([l0]))
    assert abs(st["Fz"][0, 0]) < 1e-12 and abs(st["f_chamfer"][0, 0]) < 1e-12


@pytest.mark.parametrize("extra, crossed", [(0.5, True), (1.5, False)])
def test_chamfer_crossed_uses_eps0_prime(extra, crossed):
    """[51] in its exact form (EQUATIONS.md): crossed iff eps0' = eps0 - cR < w.  eps0 =
    w + cR/2 lands on the chamfer (0.0165 mm inside its outer edge); w + 1.5 cR misses it.
    Kills: eps0 < w."""
    res = case(eps0=R4B["chamfer_width"] + extra * CR)
    assert bool(res.chamfer_crossed[0]) is crossed
    assert res.configurations(0)[0] == ("chamfer" if crossed else "blocked")


def test_tip_at_exactly_the_clearance_misses_an_unusable_chamfer():
    """EQUATIONS.md: with |eps0| <= cR the tip misses the chamfer.  At eps0 = cR exactly with a
    support whose chamfer denominator of [7]-[8] is negative (den = (K_x L_g^2 + K_theta) B -
    K_x L_g r A < 0: K_theta = 30, L_g = 2), the chamfer would not be crossable, but the peg
    never touches it: crossed.  Kills: crossed = ... | (eps0 < cR)."""
    kw = dict(Kt=30.0, Lg=2.0, theta0=0.002)
    A = np.cos(R4B["chamfer_angle"]) + 0.1 * np.sin(R4B["chamfer_angle"])
    B = np.sin(R4B["chamfer_angle"]) - 0.1 * np.cos(R4B["chamfer_angle"])
    assert (7.0 * 2.0**2 + 30.0) * B - 7.0 * 2.0 * R4B["r"] * A < 0
    res = case(eps0=R4B["R"] - R4B["r"], **kw)  # the same float as the model's cR
    assert res.configurations(0)[0] == "free"
    assert res.chamfer_crossed[0]


# ------------------------------------------------------------------ peaks inside segments

def _lip(l, e, th0, p):
    """One-point lip contact [10], [11], [75] (normalised frame)."""
    eps0p = e - (p["R"] - p["r"])
    C = p["Kx"] * (p["Lg"] - l - p["mu"] * p["r"])
    u = p["Kt"] * (eps0p + l * th0) / (C * (p["Lg"] - l) + p["Kt"])
    f1 = p["Kx"] * u
    return p["mu"] * f1, f1


def _two(l, e, th0, p):
    """Two-point contact [76]-[78], normal forces [25']-[27'] (normalised frame)."""
    cD, eps0pp = 2 * (p["R"] - p["r"]), e + (p["R"] - p["r"])
    Kx, Kt, Lg, mu, d = p["Kx"], p["Kt"], p["Lg"], p["mu"], 2 * p["r"]
    Fx = -Kx * Lg * (th0 - cD / l) - Kx * eps0pp
    M = (Kx * Lg**2 + Kt) * (th0 - cD / l) + Kx * Lg * eps0pp
    Fz = (2 * mu / l) * M + mu * (1 + mu * d / l) * Fx
    f1, f2 = (Fz / mu - Fx) / 2, (Fz / mu + Fx) / 2
    return Fz, np.maximum(f1, f2)


# (parameters, configuration whose interior holds the peak, which peak); the mutants each
# one kills: C23 the F_z vertex l* [82] in the two-point peak search, C22 the stationary
# point of the one-point lip F_z [75], C25 the f2 vertex of the reverse two-point contact.
PEAK_CASES = [
    (dict(r=6.336, R=6.435, mu=0.1, Kx=18.0, Kt=2100.0, Lg=37.0, eps0=0.13, theta0=0.0057),
     "two_point", "insertion"),
    (dict(r=6.336, R=6.405, mu=0.2, Kx=57.0, Kt=2400.0, Lg=9.2, eps0=0.07, theta0=0.02),
     "one_point_lip", "insertion"),
    (dict(r=6.336, R=6.342, mu=0.12, Kx=58.0, Kt=11000.0, Lg=45.0, eps0=0.28, theta0=-0.0066),
     "two_point_reverse", "contact"),
]


@pytest.mark.parametrize("kw, where, which", PEAK_CASES)
def test_peaks_inside_a_segment_equal_a_dense_evaluation_of_the_paper_forces(kw, where, which):
    """The exact peak (insertion F_z, or the largest normal force) over the insertion is at
    least the maximum of the paper's forces on a dense grid of the configuration's depth
    interval, and equals it: the peak lies inside that configuration here, so a wrong
    stationary point (a root of the wrong derivative) falls short of it.  The far/reverse
    configurations are the paper's with (eps0, theta0) -> (-eps0, -theta0) (mirror symmetry)."""
    p = {k: kw[k] for k in ("r", "R", "mu", "Kx", "Kt", "Lg")}
    res = evaluate_cases(chamfer_width=2.0, chamfer_angle=np.radians(45), depth=42.0, **kw)
    assert res.model_valid[0] and res.chamfer_crossed[0]
    depth = res.peak_insertion_depth[0] if which == "insertion" else res.peak_contact_depth[0]
    seg = [(a, b) for n, a, b in zip(res.configurations(0), res.segments.start[0],
                                     res.segments.end[0]) if n == where and a + 0.1 < depth < b - 0.1]
    assert len(seg) == 1  # the peak is interior to a segment of that configuration
    (a, b), = seg
    l = np.linspace(a, b, 400001)[1:-1]
    e, th0 = abs(kw["eps0"]), np.sign(kw["eps0"]) * kw["theta0"]
    if where == "two_point_reverse":
        e, th0 = -e, -th0
    fn = _lip if where == "one_point_lip" else _two
    Fz, f = fn(l, e, th0, p)
    dense = Fz.max() if which == "insertion" else f.max()
    got = res.peak_insertion_force[0] if which == "insertion" else res.peak_contact_force[0]
    assert got == pytest.approx(dense, rel=1e-7)
    assert got >= dense * (1 - 1e-12)


# ------------------------------------------------------------------ l*, wedging, validity

def test_lstar_is_clamped_to_the_hole_depth():
    """EQUATIONS.md [82]: if l* lies outside [l2, min(l2', hole depth)] the peak is at the
    nearer end.  The worked example's l* = 10.3 mm in an 8 mm hole (l2 = 5.83 mm, l2' =
    39.6 mm): l* = 8 mm.  Kills: clamping to [l2, l2'] only."""
    res = case(depth=8.0)
    assert res.l2[0] == pytest.approx(5.83, abs=0.005)
    assert res.lstar[0] == pytest.approx(8.0, abs=1e-12)


def test_exact_wedging_uses_the_two_point_tilt_cd_over_l2():
    """EQUATIONS.md, wedging exactly: the cones meet according to theta2 + atan(l2/D) against
    atan(mu), with theta2 = cD/l2 [14].  Here L_g = 1, theta0 = 0.05, mu = 0.1: l2 from [21]-
    [24] is 0.660 mm (~ cD/theta0 [25]), shallower than mu d = 1.267 mm, so the paper's test
    [49] wedges; theta2 + atan(l2/D) = 0.0500 + 0.0519 = 0.102 > atan(0.1) = 0.0997, so the
    exact test does not (cone_wedge: wedged iff the sum is < atan(mu), which reduces to [49]'s
    l2 < mu d as theta2 -> 0; EQUATIONS.md prints the inequality the other way round).
    With cR/l2 for theta2 the sum would be 0.077 and it would wedge.  Kills: th2 = cR/l2."""
    kw = dict(mu=0.1, Lg=1.0, eps0=0.3, theta0=0.05)
    res = case(**kw)
    r, R, Kx, Kt, Lg, mu = R4B["r"], R4B["R"], R4B["Kx"], R4B["Kt"], 1.0, 0.1
    cR, th0 = R - r, 0.05
    cD = 2 * cR
    a = Kx * (0.3 + cR + Lg * th0)  # [22]
    b = (Lg - mu * r) * a + Kx * Lg * cD + Kt * th0
    g = cD * (Kx * Lg**2 + Kt - Kx * Lg * mu * r)
    l2 = (b - np.sqrt(b * b - 4 * a * g)) / (2 * a)  # [23]
    assert res.l2[0] == pytest.approx(l2, rel=1e-9) and l2 == pytest.approx(0.660, abs=0.001)
    assert res.wedging[0]  # [49]: l2 < mu d
    total = cD / l2 + np.arctan(l2 / (2 * R))
    assert total > np.arctan(mu) > cR / l2 + np.arctan(l2 / (2 * R))
    assert not res.wedging_exact[0]


@pytest.mark.parametrize("f, valid", [(1.01, True), (0.99, False)])
def test_one_point_denominator_threshold_is_a_quarter(f, valid):
    """[10]-[11]: den(l) = K_x y (y - mu r) + K_theta, y = L_g - l, is least at y = mu r / 2,
    where it is K_theta - K_x (mu r)^2 / 4: the model is valid for K_theta > K_x (mu r)^2 / 4.
    A peg that touches nothing (eps0 = theta0 = 0) isolates that condition (that the model
    calls such a case invalid, although no contact uses [10], is rcc_opt's rule for
    model_valid, which tests the support alone, not EQUATIONS.md's).
    Kills: the threshold K_x (mu r)^2 / 2."""
    mu, r, Kx = R4B["mu"], R4B["r"], R4B["Kx"]
    res = case(eps0=0.0, theta0=0.0, Kt=f * Kx * (mu * r) ** 2 / 4)
    assert res.configurations(0) == ["free"]
    assert bool(res.model_valid[0]) is valid


# ------------------------------------------------------------------ design problem (problem.py)

def _problem(force_direction_error: str | None = None):
    """A design problem through the spec, as the CLI builds it: friction in [0.1, 0.3] and
    tolerance bands giving (r, R) = (6.30, 6.32) and (6.28, 6.33) mm at the clearance extremes."""
    import tomllib

    from rcc_opt.design.problem import build_problem
    from rcc_opt.spec import parse_spec

    text = """
[peg]
diameter = {min = "12.56 mm", max = "12.60 mm"}
[hole]
diameter = {min = "12.64 mm", max = "12.66 mm"}
chamfer_width = "2 mm"
chamfer_angle = "45 deg"
depth = "40 mm"
[contact]
friction = {min = 0.1, max = 0.3}
[errors]
lateral = "1 mm"
angular = "0.005 rad"
""" + PAPER_BOUNDS  # ends in [machine]
    if force_direction_error is not None:
        text += f'force_direction_error = "{force_direction_error}"\n'
    pr = build_problem(parse_spec(tomllib.loads(text)))
    assert pr.radii == ((6.30, 6.32), (6.28, 6.33)) and tuple(pr.mu) == (0.1, 0.3)
    return pr


def test_force_direction_bound_on_lg_from_above_uses_the_least_friction_and_radius():
    """[69], lambda = 1: tan(phi) = 1/(L_g/r - 2 mu) >= tan(phi_err) iff L_g <= r (2 mu +
    cot(phi_err)); over mu in [0.1, 0.3] and r in {6.30, 6.28} the bound that holds for every
    scenario is at mu = 0.1, r = 6.28: 6.28 (0.2 + cot(0.2)) = 32.39 mm.  At that L_g the
    least friction and smallest peg are exactly at the limit (jamming_angle = phi_err).
    Kills: 2 max(mu)."""
    from rcc_opt.model.insertion import jamming_angle

    phi = 0.2
    pr = _problem("0.2 rad")
    expected = 6.28 * (2 * 0.1 + 1 / np.tan(phi))
    assert pr.lg_max_force_direction == pytest.approx(expected, rel=1e-12)
    assert float(jamming_angle(expected, 6.28, 0.1)) == pytest.approx(phi, rel=1e-9)
    assert float(jamming_angle(expected, 6.30, 0.3)) > phi


def test_force_direction_bound_on_lg_from_below_uses_the_largest_friction_and_radius():
    """[60]'s other branch: below L_g = mu r, tan(phi) = 1/(2 mu - L_g/r), so sliding needs
    L_g >= r (2 mu - cot(phi_err)); with phi_err = 70 deg > atan(1/(2 mu)) at mu = 0.3 the
    bound binds, at mu = 0.3, r = 6.30 (the largest peg): 6.30 (0.6 - cot 70 deg) = 1.487 mm.
    Kills: min(r)."""
    from rcc_opt.model.insertion import jamming_angle

    phi = np.radians(70.0)
    pr = _problem("70 deg")
    expected = 6.30 * (2 * 0.3 - 1 / np.tan(phi))
    assert pr.lg_min_force_direction == pytest.approx(expected, rel=1e-12)
    assert float(jamming_angle(expected, 6.30, 0.3)) == pytest.approx(phi, rel=1e-9)
    assert float(jamming_angle(expected, 6.28, 0.3)) > phi  # the smaller peg is not binding


def test_chamfer_margin_is_w_minus_eps0_prime_on_both_sides_of_the_clearance():
    """[51] exactly: the chamfer is crossed while eps0' = eps0 - cR < w, so the margin is
    w - eps0' = w + cR - eps0, continuous across eps0 = cR (where the tip starts to touch the
    chamfer).  Kills: w - eps0 for |eps0| <= cR."""
    pr = _problem()
    r, R = 6.30, 6.32
    cR = R - r
    eps0 = np.array([0.5 * cR, cR * (1 - 1e-9), cR * (1 + 1e-9), 1.0])
    res = evaluate_cases(r=r, R=R, chamfer_width=2.0, chamfer_angle=np.radians(45), depth=40.0,
                         mu=0.1, Kx=7.0, Kt=53000.0, Lg=45.0, eps0=eps0, theta0=0.0)
    m = pr.margins(res, {"Kx": 7.0, "Kt": 53000.0, "Lg": 45.0})["chamfer_crossed"]
    assert m == pytest.approx(2.0 + cR - eps0, rel=1e-9)


# ------------------------------------------------------------------ exact solver: stop reasons

@pytest.mark.parametrize("mu, crossed", [(0.5, True), (0.7, False), (1.0, False)])
def test_a_friction_locked_chamfer_stops_the_exact_run_without_a_solution_not_a_wedge(mu, crossed):
    """A 30 deg chamfer (tan(alpha) = 0.577) locks for mu > tan(alpha): B = sin(alpha) -
    mu cos(alpha) < 0 in [5], so the chamfer contact alone would need a negative normal force
    to let the peg slide down it, and the closed forms say blocked ([51], chamfer not crossed).
    The exact solver then finds no valid active set at first contact: stop_reason
    "no_solution".  "wedged" is kept for a two-point set that needs a negative normal force
    (rcc_opt/exact.py, simulate_exact).  Kills: the wedge flag for one-contact sets."""
    from rcc_opt.exact import simulate_exact

    alpha = np.radians(30.0)
    assert bool(np.sin(alpha) - mu * np.cos(alpha) < 0) is (not crossed)
    kw = dict(r=6.336, R=6.3525, chamfer_width=2.0, chamfer_angle=alpha, depth=10.0, mu=mu,
              Kx=7.0, Kt=53000.0, Lg=45.0, eps0=1.0, theta0=0.0)
    closed = evaluate_cases(**kw)
    res = simulate_exact(**kw)
    assert bool(closed.chamfer_crossed[0]) is crossed and res.chamfer_crossed is crossed
    assert res.stop_reason == ("depth" if crossed else "no_solution")

"""The design NLP: the symbolic closed-form model of every scenario, solved by IPOPT via CasADi.

For a finite scenario set the robust problem is

    minimise t  over  z = (log K_x, log K_theta, L_g / L_ref, t)
    s.t.  t >= F_jk(z)                    every peak candidate k of every scenario j
          F_z,jk(z) <= machine force      [55], [56] (jamming with a compliant support)
          f_jk(z) <= contact-force limit  (optional)
          no wedging, chamfer crossed, model validity, force-direction limit
          bounds on z.

Maximum over depth, exactly: with the configuration sequence of each scenario fixed (the
"template", found numerically at the current design and re-identified every outer iteration),
the peak of each force on a segment [a, b] lies at a, at b or at a closed-form stationary point
clipped to [a, b] (l* [82] for the two-point F_z, the vertices of f1 and f2, the root of the
one-point derivative; see :func:`rcc_opt.model.configurations.stationary_depths`).  Every
candidate is a real depth of the segment, so max over candidates equals the segment maximum; at
a clip the value is C1 (the derivative of F vanishes at the stationary point).  Segment ends are
the closed-form transition depths (l2, l2' [23], [24], line onset, ...), also smooth in z.  No
smoothing changes the physics: a template that no longer matches is replaced in the next outer
iteration, and only the numeric certification on the dense grid decides what is reported.

No wedging [49] is written as a condition valid for every template: two-point contact starts
from one-point lip contact where q(l) = a l^2 - b l + g [21] turns negative, so "it has not
begun by l_w = mu d" is q >= 0 on the whole lip interval [l0, l_w] (normalised by g: the minimum
of q there, at its vertex b/2a clipped to the interval; :func:`lip_q_min`); from tip
contact it begins at cD/|theta1|, so theta1 >= -cD/l_w.  Each holds when the other family
applies (not derived; tests/test_design_fuzzed.py checks both rows together against the numeric
model's wedging verdict, and a review found no counterexample in 2 million random frames).
"""
from __future__ import annotations

import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, replace

import numpy as np

from ..caches import PerThread, remember
from ..model import configurations as cf
from ..model.configurations import (CHAMFER, FORCE_KEYS, FREE, LINE, LINE_FAR, LIP, TWO, TWO_REV,
                                    Frame)
from .problem import RobustProblem, Scenarios, VARIABLES

NONZERO_FORCES = {
    cf.CHAMFER: ("f_chamfer",), cf.LIP: ("f_near_lip",), cf.TIP: ("f_near_tip",),
    cf.LINE: ("f_near_lip", "f_near_tip"), cf.TWO: ("f_near_lip", "f_far_tip"),
    cf.LIP_FAR: ("f_far_lip",), cf.TIP_FAR: ("f_far_tip",), cf.LINE_FAR: ("f_far_lip", "f_far_tip"),
    cf.TWO_REV: ("f_far_lip", "f_near_tip"),
}


@dataclass(frozen=True)
class Template:
    """The configuration sequence of one scenario at a design, with the root of each boundary."""

    sigma: float
    codes: tuple
    roots: tuple  # per boundary: "default", "small" or "large" (quadratic roots of [21])


def identify_templates(problem: RobustProblem, support: dict, sc: Scenarios) -> list[Template]:
    """Configuration sequences of the scenarios at ``support`` (numeric model)."""
    res = problem.evaluate(support, sc)
    seg = res.segments
    quad: dict = {}

    def roots_of(mirror: bool):
        """Both roots of [21] in every scenario's frame (mirrored: the far family's), computed
        once per call for all scenarios (elementwise: each scenario's are its own)."""
        if mirror not in quad:
            a, b, g = cf.two_point_quadratic(res.frame.mirrored() if mirror else res.frame)
            with np.errstate(divide="ignore", invalid="ignore"):
                quad[mirror] = (cf.smaller_root(np, a, b, g), cf.larger_root(np, a, b, g))
        return quad[mirror]

    out = []
    # as Python lists (a row's segments in use are a prefix: -1 after them)
    for i, (row, start, sigma) in enumerate(zip(seg.code.tolist(), seg.start.tolist(),
                                                 res.sigma.tolist())):
        codes = tuple(c for c in row if c >= 0)
        roots = []
        for k in range(1, len(codes)):
            c0, c1 = codes[k - 1], codes[k]
            kind = "default"
            if {c0 % 10, c1 % 10} == {LIP, TWO}:
                small, large = (r[i] for r in roots_of(c0 >= 10 or c1 >= 10))
                l = start[k]
                kind = "small" if abs(small - l) <= abs(large - l) else "large"
            roots.append(kind)
        out.append(Template(sigma=sigma, codes=codes, roots=tuple(roots)))
    return out


def _boundary(X, c0, c1, root, p):
    if root in ("small", "large"):
        qq = p.mirrored() if c0 >= 10 or c1 >= 10 else p
        fn = cf.smaller_root if root == "small" else cf.larger_root
        return fn(X, *cf.two_point_quadratic(qq))
    return cf.boundary(c0, c1, p)


SCENARIO_FIELDS = ("eps0", "theta0", "mu", "r", "R")
CHAMFER_MARGIN = 1e-5  # of the chamfer width
# q/g > 0 on the lip interval (lip_q_min) is strict: where q's minimum touches 0 before l_w the
# numeric model finds a two-point interval about 2e-3 mm long, and wedging (a random spec's NLP
# converged on min q/g = 0 at 8.44 mm, in a review's run at 9.8-10.0 mm, l_w 10.2 mm; the
# certification found the peg wedged).  100x IPOPT's tol; where the row binds at l_w it moves
# the two-point onset 1e-7 to 4e-7 mm deeper (four designs of a review)
WEDGE_MARGIN = 1e-7


def scenario_terms(problem: RobustProblem, data, tpl: Template, Kx, Kt, Lg):
    """Symbolic peak candidates and constraints of one scenario under its template.

    ``data`` = (eps0, theta0, mu, r, R) of the scenario, numbers or NLP parameters.
    """
    from ..model.backend import xp

    eps0, theta0, mu, r, R = data
    X = xp(Kx, Kt, Lg, eps0)
    de, dt = problem.sag(Kx, Kt, Lg)
    s = tpl.sigma
    p = Frame(r=r, R=R, w=problem.w, alpha=problem.alpha, mu=mu, Kx=Kx, Kt=Kt, Lg=Lg,
              e=s * (eps0 + de), th0=s * (theta0 + dt))
    depth = problem.depth
    codes = tpl.codes
    Fz, fc, wedge, other = [], [], [], []
    if codes[0] == cf.BLOCKED:
        other.append(("chamfer_crossed", (p.w - p.eps0p) / p.w - CHAMFER_MARGIN))
        return Fz, fc, wedge, other
    starts = [(-p.eps0p * p.tana) if codes[0] == CHAMFER else 0.0 * p.e]
    for k in range(1, len(codes)):
        starts.append(X.fmin(_boundary(X, codes[k - 1], codes[k], tpl.roots[k - 1], p), depth))
    ends = starts[1:] + [depth + 0.0 * p.e]
    theta_m2 = 2 * p.c  # theta_m^2 [15]
    for k, c in enumerate(codes):
        # the tilt test of model_valid (rcc_opt/model/cases.py, max_tilt): |theta| < theta_m at
        # the ends of the configurations, as 1 - theta^2/theta_m^2 >= TILT_MARGIN (smooth).  The
        # rows that can bind: both ends of the chamfer (theta linear in its travel, a jump at its
        # bottom) and the start of every contact state after it; a free state's tilt is its
        # successor's start, a line's is 0, and the end of a one- or two-point state is either
        # the next state's start or the hole depth, where l |theta| <= cD keeps it below theta_m
        ls = (() if not problem.tilt_rows or c in (FREE, cf.BLOCKED, LINE, LINE_FAR) else
              (starts[k], ends[k]) if c == CHAMFER else (starts[k],))
        for l in ls:
            th = cf.evaluate(c, l, p)["theta"]
            other.append(("tilt_validity", 1 - th * th / theta_m2 - TILT_MARGIN))
        if c in (FREE, cf.BLOCKED):
            continue
        a, b = starts[k], ends[k]
        ls = [a, b] + [X.fmin(X.fmax(x, a), b) for x in cf.stationary_depths(c, p)]
        for l in ls:
            st = cf.evaluate(c, l, p)
            Fz.append(st["Fz"])
            fc.extend(st[key] for key in NONZERO_FORCES[c])
    lw = p.mu * p.d  # [49]
    if codes[0] == CHAMFER:
        wedge.append(lip_q_min(X, p, 0.0 * p.e, lw) - WEDGE_MARGIN)  # q > 0 on [0, l_w] [21]
        wedge.append(1 + cf.tip_tilt(p) * lw / p.cD)  # theta1 >= -cD/l_w [12], [14]
        # [51] is strict (eps0' < w): keep CHAMFER_MARGIN of the width so that the optimum, which
        # may lie on this constraint, is certified crossed in floating point
        other.append(("chamfer_crossed", (p.w - p.eps0p) / p.w - CHAMFER_MARGIN))
        den = p.Dd * p.B - p.Kx * p.Lg * p.r * p.A  # [7], [8]
        other.append(("chamfer_stable", den / (p.Dd * p.B) - 0.01))
    elif codes[0] == FREE and len(codes) > 1:
        q = p if codes[1] == LIP else p.mirrored()
        wedge.append(lip_q_min(X, q, cf.first_lip_contact(q), lw) - WEDGE_MARGIN)
    return Fz, fc, wedge, other


def lip_q_min(X, q: Frame, l0, lw):
    """No two-point contact from lip contact before l_w [49]: min of q(l)/g over [l0, l_w].

    q(l) = a l^2 - b l + g is the quadratic of [21] in frame ``q`` (the near or the mirrored
    family), lip contact beginning at depth l0 (0 after the chamfer, the first lip contact of a
    free entry).  Two-point contact begins where q turns negative [23], so the peg does not wedge
    by the paper's criterion exactly when q >= 0 on [l0, l_w].  For a > 0 the minimum lies at the
    vertex b/2a clipped to the interval; for a <= 0 (q concave) at one of its ends.  An entry
    with l0 >= l_w (first lip contact deeper than l_w) is judged at l0, as before.

    A departure from the first version of this row, q(l_w) >= 0: that also holds when the whole
    two-point interval [l2, l2'] lies before l_w, where the peg wedges; the NLP of a random spec
    (tests/test_design_fuzzed.py, WEDGE_BEFORE_LW_SPEC) converged on l2' = l_w, every such design
    failed certification, and the design ended 'failed'.  The row is continuous in the support
    (at a = 0 both branches give the lower end of a linear q) and C1 where the vertex is clipped
    (the derivative of q in l vanishes there).  tests/test_design_fuzzed.py compares its sign
    with the numeric model's wedging verdict (rcc_opt.model.cases) on random supports.
    """
    a, b, g = cf.two_point_quadratic(q)

    def q_over_g(l):
        return 1 - (b / g) * l + (a / g) * l**2

    hi = X.fmax(lw, l0)
    convex = a > 0
    vertex = b / (2 * X.where(convex, a, 1.0 + 0.0 * a))
    return X.where(convex, q_over_g(X.fmin(X.fmax(vertex, l0), hi)),
                   X.fmin(q_over_g(l0), q_over_g(hi)))


# |theta| <= sqrt(1 - TILT_MARGIN) theta_m in the NLP, so that the certification's strict
# max_tilt < theta_m holds in floating point where the optimum lies on it
TILT_MARGIN = 0.01
_CACHE: dict = {}
NLP_CACHE_SIZE = 64  # template sets whose solutions are kept per problem (RobustProblem._nlps)
# (nlp_structure, templates) -> a built DesignNLP's graph, functions and IPOPT solvers, one cache
# per thread: a solver's stats() are read after its call, and a Dask worker with several threads
# (an existing cluster, --scheduler) may run two designs of one structure at once
_SHARED = PerThread()


def _nlps() -> dict:
    """This thread's cache of built NLPs."""
    return _SHARED.dict


# a built NLP with its solvers holds about 2 MB: 32 of them (a design builds 3-6) took a worker's
# memory over 80 random designs from 346 to 409 MB; 128 took it to 643 MB
NLP_SHARED_SIZE = 32


def nlp_structure(problem: RobustProblem) -> tuple:
    """Every number of ``problem`` that a DesignNLP graph holds as a constant.

    The scenario data (eps0, theta0, mu, r, R of each scenario) and the objective scale are NLP
    parameters; the rest of the problem is baked into the graph: the hole geometry and the
    payload (scenario_terms, template_function's key), the support bounds (fixed variables,
    L_ref, the variable bounds), the objective, the force limits, the friction and clearance
    extremes (the model-validity row) and the force-direction bound on L_g.  Two problems
    with equal structure get the same graph for the same templates, so a design shares the
    built NLPs (and their IPOPT solvers) of an earlier design of that structure, e.g. the
    neighbouring point of a study sweeping the error box.  Left out: the error box, the
    friction and clearance ranges beyond their largest friction and largest peg radius (they
    enter through the scenario data; the two largest are the model-validity row's constant),
    the force-direction error beyond lg_max_force_direction, and the spec itself.
    tests/test_design.py perturbs every field of RobustProblem and checks that a problem shares
    an NLP exactly when its graph, bounds and rows are those of the fresh build."""
    return (problem.w, problem.alpha, problem.depth, problem.payload_force, problem.payload_arm,
            tuple((v, tuple(problem.bounds[v])) for v in VARIABLES), problem.objective,
            problem.max_insertion_force, problem.max_contact_force, max(problem.mu),
            max(r for r, _ in problem.radii), problem.lg_max_force_direction,
            problem.lg_min_force_direction, problem.tilt_rows)


def clear_nlp_cache() -> None:
    """Forget this thread's shared built NLPs (tests that change how solvers are built)."""
    _nlps().clear()

# working set of DesignNLP.solve: objective candidates within this fraction of the largest, and
# limits with less normalised margin than this, are given to IPOPT at first; a violated row
# joins at the next round (at most WORKING_ROUNDS, then every row)
WORKING_OBJ = 0.5
WORKING_MARGIN = 0.5
WORKING_TOL = 1e-8
WORKING_ROUNDS = 8
FALLBACK_MAX_ITER = 200  # iterations of the exact-Hessian second try
MAX_ITER = 100  # iterations of a quasi-Newton solve (see DesignNLP._solver)
# the same in phase 1 of the multi-start (design/solve.py), which only ranks the starts: on the
# built-in problem the bound-midpoint start's first solve ran 100 iterations (0.33 s of a 0.86 s
# design) wandering where its templates no longer held, and then joined the seed's path.  Over
# 127 designs (problems/ and 120 random specs of benchmarks/fuzz_design.py, 60 of them --rich)
# a cap of 40 gave the same status and objective on every one, in 108 s instead of 117 s
PHASE1_MAX_ITER = 40


def template_function(problem: RobustProblem, tpl: Template):
    """CasADi Function (Kx, Kt, Lg, scenario data) -> (F_z candidates, contact-force candidates,
    wedging margins, other margins) of one template, built once and cached: the symbolic model
    graph of a configuration sequence does not depend on the scenario's numbers."""
    key = (tpl, problem.w, problem.alpha, problem.depth, problem.payload_force, problem.payload_arm,
           problem.tilt_rows)
    if key not in _CACHE:
        return remember(_CACHE, key, build_template(problem, tpl), 512)
    return _CACHE[key]


# The NLP meets the force limits with this relative back-off.  The NLP's force candidates and
# the numeric model's peaks differ by a few 1e-8 relative where a limit binds (a review's spec:
# the NLP met F_z <= 100 N, the certification of the same corner found 100.0000049 N, and the
# design ended "failed: insertion_force by 4.927e-06 N"); 1e-6 of the limit covers that and
# is far below the 4 figures a report prints.  A limit set within the back-off above the
# least force any support reaches makes the backed-off NLP infeasible (design_paper with
# max_contact_force 3.4e-7 relative above its optimum ended "failed"): :meth:`DesignNLP.solve`
# then solves again with the limits as written (BACKOFF_RETRY), and the certification judges
# that answer as any other.
FORCE_BACKOFF = 1e-6
# IPOPT statuses of a solve that found its rows unsatisfiable: with a back-off on a force
# limit, the solve is tried again without it
BACKOFF_RETRY = ("Infeasible_Problem_Detected", "Restoration_Failed")
FORCE_ROWS = ("insertion_force", "contact_force_limit")
# the kinds of a template's NLP rows, in DesignNLP's order, with their bounds (normalised)
ROW_BOUNDS = {"objective": (0.0, np.inf), "insertion_force": (-np.inf, 1.0 - FORCE_BACKOFF),
              "contact_force_limit": (-np.inf, 1.0 - FORCE_BACKOFF), "no_wedging": (0.0, np.inf)}


def rows_function(problem: RobustProblem, tpl: Template):
    """(CasADi Function, blocks) of the NLP rows of one scenario of template ``tpl``.

    The Function maps (Kx, Kt, Lg, scenario data, t, objective scale s) to one column: the
    objective rows t - F/s (F the objective's candidates), the insertion-force limits
    F_z/F_max, the contact-force limits f/f_max (when a limit is given), the wedging margins
    and the other margins of :func:`template_function`; blocks: (row kind, count) in that order
    (an other margin is a kind of its own).  The normalisations are part of the cached SX graph,
    so a DesignNLP's MX graph is one map call per template: every CasADi operator on MX costs
    about 0.1 ms from Python (SWIG's overload resolution), and building the rows there took
    most of the 8-10 ms of a new DesignNLP."""
    key = ("rows", tpl, problem.w, problem.alpha, problem.depth, problem.payload_force,
           problem.payload_arm, problem.objective, problem.max_insertion_force,
           problem.max_contact_force, problem.tilt_rows)
    if key in _CACHE:
        return _CACHE[key]
    import casadi as ca

    fn, names = template_function(problem, tpl)
    Kx, Kt, Lg, t, s = (ca.SX.sym(n) for n in ("Kx", "Kt", "Lg", "t", "s"))
    d = ca.SX.sym("d", len(SCENARIO_FIELDS))
    Fz, fc, wedge, other = fn(Kx, Kt, Lg, d)
    obj = fc if problem.objective == "peak_contact_force" else Fz
    parts = [("objective", t - obj / s), ("insertion_force", Fz / problem.max_insertion_force)]
    if problem.max_contact_force is not None:
        parts.append(("contact_force_limit", fc / problem.max_contact_force))
    parts.append(("no_wedging", wedge))
    parts += [(n, other[r]) for r, n in enumerate(names)]
    parts = [(n, e) for n, e in parts if e.shape[0]]
    rows = ca.vertcat(*[e for _, e in parts]) if parts else ca.SX(0, 1)
    out = (ca.Function("rows", [Kx, Kt, Lg, d, t, s], [rows]),
           [(n, e.shape[0]) for n, e in parts])
    return remember(_CACHE, key, out, 512)


def build_template(problem: RobustProblem, tpl: Template, fast: bool = True):
    """(Function, names of the other margins) of :func:`template_function`, built anew.

    fast: build the graph with :class:`rcc_opt.model.backend.Sym` scalars (direct SX
    operations, about 7x faster from Python than CasADi's operators); False: with CasADi's
    operators.  Both give the same graph (tests/test_model.py)."""
    import casadi as ca

    from ..model.backend import sym, unwrap

    wrap = sym if fast else (lambda v: v)
    Kx, Kt, Lg = ca.SX.sym("Kx"), ca.SX.sym("Kt"), ca.SX.sym("Lg")
    d = ca.SX.sym("d", len(SCENARIO_FIELDS))
    data = [wrap(d[i]) for i in range(len(SCENARIO_FIELDS))]
    Fz, fc, wedge, other = scenario_terms(problem, data, tpl, wrap(Kx), wrap(Kt), wrap(Lg))
    outs = [ca.vertcat(*[unwrap(e) for e in v]) if v else ca.SX(0, 1)
            for v in (Fz, fc, wedge, [e for _, e in other])]
    # common subexpressions merged: the model's formulas recompute shared terms (A, B, D, the
    # frame's clearances...) in every configuration and candidate; merged, a template has about
    # half the instructions (303 -> 180 on design_uncertain's first), which every evaluation of
    # g and of its Jacobian inside IPOPT runs.  The same operations on the same inputs: the
    # values are the same
    outs = ca.cse(outs)
    return ca.Function("tpl", [Kx, Kt, Lg, d], outs), [n for n, _ in other]


def _dldp(fns: dict, G, zz, Pv, p, z, lam_g) -> np.ndarray:
    """d(objective)/d(scenario data): d/dp of the Lagrangian t + lam' g of an NLP (graph G
    of (zz, Pv)) at the solution (z, lam_g) for parameter values p, without the objective
    scale's entry of p; the CasADi function is built on first use into fns (_LazySens)."""
    import casadi as ca

    fn = fns.get("dLdp")
    if fn is None:
        lam = ca.MX.sym("lam", G.shape[0])
        fn = fns["dLdp"] = ca.Function("dLdp", [zz, Pv, lam], [ca.jacobian(ca.dot(lam, G), Pv)])
    return np.array(fn(z, p, lam_g)).ravel()[:-1]


class _LazySens:
    """d(objective)/d(scenario data), (5, N) in N per unit, computed on first use only.

    It keeps the NLP's graph, functions and parameter values, not the DesignNLP: a solution
    the problem stores (DesignNLP.solve) would otherwise hold the DesignNLP and with it the
    problem, a reference cycle that only the cyclic garbage collector frees (20 of 40
    designs' problems were still alive after 40 designs, 2 MB each)."""

    def __init__(self, nlp, z, lam_g):
        self._args = (nlp._fns, nlp._G, nlp._zz, nlp._Pv, nlp.p_all, nlp.scale, z, lam_g)
        self._val = None

    def __array__(self, dtype=None, copy=None):
        if self._val is None:
            fns, G, zz, Pv, p, scale, z, lam_g = self._args
            self._val = (_dldp(fns, G, zz, Pv, p, z, lam_g)
                         .reshape(len(SCENARIO_FIELDS), -1, order="F") * scale)
        return self._val if dtype is None else self._val.astype(dtype)

    def __getitem__(self, k):
        return np.asarray(self)[k]


#: IPOPT return statuses that count as converged.  CasADi's stats()["success"] is also True for
#: "Solved_To_Acceptable_Level" (IPOPT stalled for acceptable_iter iterations within the looser
#: acceptable_tol, with up to 1e-2 of constraint violation by default) and for
#: "Feasible_Point_Found"; neither is the converged optimum at tol, so neither may lead to a
#: design called optimal.  Such a solve gets the exact-Hessian second try like any other that did
#: not converge (tests/test_design.py::test_an_acceptable_level_stop_is_not_converged).
CONVERGED = ("Solve_Succeeded",)


def converged(stats: dict) -> bool:
    """Whether an IPOPT solve (its CasADi ``stats()``) converged to tol: see CONVERGED."""
    return bool(stats["success"]) and stats["return_status"] in CONVERGED


@dataclass(frozen=True)
class NLPSolution:
    support: dict
    objective: float
    status: str
    success: bool  # converged(): IPOPT's Solve_Succeeded, nothing looser
    iterations: int
    time_s: float
    lam: dict  # name -> summed multiplier of the normalised constraints
    max_violation: float
    scale: float  # objective scale: objective = t * scale (N)
    d_scenarios: np.ndarray  # (5, N): d objective / d (eps0, theta0, mu, r, R) of each scenario
    bound_sensitivity: dict  # variable -> d objective / d (its active bound), N per unit
    fallbacks: int = 0  # second tries with the exact Hessian after a solve that did not converge


@contextmanager
def keep_interrupts():
    """Let a Ctrl-C (or a SIGTERM the command line handles) during an IPOPT solve stop the
    program.

    CasADi checks for signals while IPOPT runs, catches the exception a Python handler raises
    (KeyboardInterrupt, or the command line's Terminated), ends the solve with status
    "NonIpopt_Exception_Thrown" and clears it (casadi issue #2006), so a design went on as if
    one solve had failed and finished with exit status 0.  While the block runs (main thread;
    SIGINT with Python's default handler, SIGTERM with a Python handler, rcc_opt/cli.py) a
    handler notes the signal; afterwards it is raised again (a SIGTERM by calling the handler
    it replaced, which raises its own exception)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    sigint = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    term = signal.getsignal(signal.SIGTERM)
    sigterm = callable(term)  # a Python handler, not SIG_DFL / SIG_IGN / None
    if not (sigint or sigterm):
        yield
        return
    hit = []

    def note(signum, frame):
        hit.append(signum)
        raise KeyboardInterrupt

    if sigint:
        signal.signal(signal.SIGINT, note)
    if sigterm:
        signal.signal(signal.SIGTERM, note)
    try:
        yield
    finally:
        if sigint:
            signal.signal(signal.SIGINT, signal.default_int_handler)
        if sigterm:
            signal.signal(signal.SIGTERM, term)
        if signal.SIGTERM in hit:
            term(signal.SIGTERM, None)  # the command line's handler: raises Terminated
    if hit:
        raise KeyboardInterrupt


class DesignNLP:
    """Build and solve the NLP for a scenario set and its templates.

    The scenario data are NLP parameters, and each template's closed-form graph is one cached
    CasADi Function mapped over the scenarios that share it (MX, no inlining), so building an
    NLP costs little.  A built NLP (graph, functions, IPOPT solvers) is kept in a per-thread
    cache keyed by :func:`nlp_structure` and the templates, so a later NLP with the same
    templates, in this design or another of the same structure, is not built again (4-6 ms for
    the graph and 6-8 ms per IPOPT solver: about 40-70 ms of a design on problems/ when
    repeated, benchmarks/results.md rows "rcc_opt" and "rcc_opt, new NLPs").  A reused solver
    gives bitwise the same designs as a new one (tests/test_design.py, tests/test_study.py): the
    cached entry's row masks are read-only, so a use of it cannot change them for the next (the
    working set once wrote into the objective-row mask of an NLP without objective rows, and a
    study point's L_g moved in its last digits when its chunk was designed again).  The
    solutions an NLP found (see :meth:`solve`) stay with the problem: they are this design's.
    """

    def __init__(self, problem: RobustProblem, scenarios: Scenarios, templates: list[Template],
                 scale: float):
        import casadi as ca

        self.problem = problem
        self.scale = max(scale, 1e-9)
        self.pval = np.stack([getattr(scenarios, f) for f in SCENARIO_FIELDS]).ravel(order="F")
        key = tuple(templates)
        # per problem: the solutions found so far (the multi-start's shortcut, see solve); they
        # belong to this design's scenario data and must not leak into another design
        # (scenario data bytes -> NLPSolution of a converged solve without trust radius)
        self._solved = problem._nlps.get(key)
        if self._solved is None:
            self._solved = remember(problem._nlps, key, {}, NLP_CACHE_SIZE)
        skey = (nlp_structure(problem), key)
        shared = _nlps()
        cached = shared.pop(skey, None)
        if cached is not None:
            shared[skey] = cached  # most recently used last
            self.__dict__.update(cached)
            return
        b = problem.bounds
        self.Lref = max(b["Lg"][1], 1.0)
        z = []
        vals = {}
        for v in VARIABLES:
            lo, hi = b[v]
            if lo == hi:
                vals[v] = lo
            else:
                sym = ca.MX.sym(v)
                z.append((v, sym))
                vals[v] = ca.exp(sym) if v != "Lg" else sym * self.Lref
        t = ca.MX.sym("t")
        s_obj = ca.MX.sym("scale")  # objective scale, a parameter so that the NLP can be reused
        N = len(scenarios)
        P = ca.MX.sym("p", len(SCENARIO_FIELDS), N)
        self.names = [v for v, _ in z]
        Kx, Kt, Lg = vals["Kx"], vals["Kt"], vals["Lg"]
        g, lbg, ubg, gname = [], [], [], []

        gscen = []  # scenario of each row (-1: none)

        def book(n, lo, hi, name, scen=None):  # bounds, name and scenario of n new rows
            lbg.extend([lo] * n)
            ubg.extend([hi] * n)
            gname.extend([name] * n)
            gscen.extend([-1] * n if scen is None else scen)

        def add(expr, lo, hi, name, scen=None):
            g.append(expr)
            book(expr.shape[0], lo, hi, name, scen)

        groups: dict = {}
        for j, tpl in enumerate(templates):
            groups.setdefault(tpl, []).append(j)
        for tpl, cols in groups.items():
            fn, blocks = rows_function(problem, tpl)
            R, n = sum(c for _, c in blocks), len(cols)
            if not R:
                continue
            # one column of rows per scenario; vec runs scenario after scenario, and the rows
            # are taken kind by kind (each kind's rows of every scenario in turn)
            v = ca.vec(fn.map(n)(Kx, Kt, Lg, P[:, cols], t, s_obj))
            perm, off = [], 0
            for kind, c in blocks:
                perm += [j * R + off + i for j in range(n) for i in range(c)]
                book(n * c, *ROW_BOUNDS.get(kind, (0.0, np.inf)), kind,
                     [cols[j] for j in range(n) for _ in range(c)] if kind == "objective" else None)
                off += c
            g.append(v[perm])
        # model validity of the one-point formulas: K_theta > K_x (mu r)^2/4 [10]-[11]
        mur = max(problem.mu) * max(r for r, _ in problem.radii)
        # (without friction the condition holds for every support: the row would divide by 0)
        add((Kt / (Kx * mur**2 / 4) - 1.01 if mur > 0 else 1.0) + 0 * t, 0.0, ca.inf,
            "model_validity")
        Lmax = problem.lg_max_force_direction
        if Lmax is not None:
            # [69] with lambda = 1: tan(phi) = 1/(L_g/r - 2 mu) >= tan(phi_err) unless 1/mu binds
            add(Lg / Lmax + 0 * t, -ca.inf, 1.0, "force_direction")
        Lmin = problem.lg_min_force_direction
        if Lmin is not None:  # [60]'s other branch: L_g >= r (2 mu - cot phi_err)
            add(Lg / Lmin + 0 * t, 1.0, ca.inf, "force_direction")
        self.gname = gname
        self.gscen = np.array(gscen)
        self.isobj = np.array(gname) == "objective"  # rows t - F / scale >= 0, the only ones with t
        self.isforce = np.isin(np.array(gname), FORCE_ROWS)  # the limits the back-off applies to
        for a in (self.gscen, self.isobj, self.isforce):
            a.flags.writeable = False  # shared by every user of the cached entry: never written
        zz = ca.vertcat(*[s for _, s in z], t)
        self.lbx, self.ubx = [], []
        for v, _ in z:
            lo, hi = b[v]
            if v == "Lg":
                self.lbx.append(lo / self.Lref)
                self.ubx.append(hi / self.Lref)
            else:
                self.lbx.append(np.log(lo))
                self.ubx.append(np.log(hi))
        # the epigraph variable bounds peak forces, which are >= 0 (a peak over depth includes
        # the zero force at first contact).  An NLP with no objective row (every scenario
        # blocked on the chamfer) is unbounded below without t >= 0: IPOPT ran to max_iter
        # towards t = -3e12 on a random infeasible spec (benchmarks/fuzz_design.py --rich).
        # With objective rows t is bounded by them and left free (a bound there changes
        # IPOPT's barrier path and cost iterations)
        self.lbx.append(-ca.inf if any(n == "objective" for n in gname) else 0.0)
        self.ubx.append(ca.inf)
        self.lbg, self.ubg = tuple(lbg), tuple(ubg)
        # shared by every user of the cached entry: tuples, read by copy (as the masks below)
        self.names, self.gname = tuple(self.names), tuple(gname)
        self.lbx, self.ubx = tuple(self.lbx), tuple(self.ubx)
        Pv = ca.vertcat(ca.vec(P), s_obj)
        G = ca.vertcat(*g)
        self.gfun = ca.Function("g", [zz, Pv], [G])
        self._G, self._zz, self._Pv = G, zz, Pv
        self._fns = {}  # built on first use (_dldp's "dLdp"), shared with the cache entry
        self._solvers = {}  # working set (row mask bytes) -> IPOPT solver on those rows
        # the graph, its functions and solvers: shared by every problem of the same structure
        # (not the problem itself, nor the per-design solutions)
        remember(shared, skey, {k: v for k, v in self.__dict__.items()
                                if k not in ("pval", "scale", "problem", "_solved")},
                 NLP_SHARED_SIZE)

    @property
    def p_all(self):
        return np.concatenate([self.pval, [self.scale]])

    def distance(self, a: dict, b: dict) -> float:
        """Largest change of a scaled design variable between two supports."""
        za, zb = self.z_of(a, 0.0), self.z_of(b, 0.0)
        return float(max([abs(x - y) for x, y in zip(za[:-1], zb[:-1])], default=0.0))

    def z_of(self, support: dict, t: float) -> list:
        z = []
        for v in self.names:
            lo, hi = self.problem.bounds[v]
            x = min(max(support[v], lo), hi)
            z.append(x / self.Lref if v == "Lg" else np.log(x))
        return z + [t]

    def support_of(self, z) -> dict:
        out = {}
        for v in VARIABLES:
            lo, hi = self.problem.bounds[v]
            if lo == hi:
                out[v] = lo
            else:
                x = float(z[self.names.index(v)])
                if v == "Lg":
                    # IPOPT meets the force_direction rows to its tolerance (1e-9 rad over, on a
                    # random spec, where it binds); the rows are bounds on L_g alone, so the
                    # support is clipped onto them and the numeric check sees them met
                    lo, hi = self.problem.lg_range()
                out[v] = float(np.clip(x * self.Lref if v == "Lg" else np.exp(x), lo, hi))
        return out

    def g_at(self, support: dict) -> np.ndarray:
        """Every row of g at ``support`` with the epigraph variable t = 0."""
        return np.array(self.gfun(self.z_of(support, 0.0), self.p_all)).ravel()

    def start_t(self, support: dict, g: np.ndarray | None = None) -> float:
        """The NLP's objective at ``support`` (the least feasible t); g: :meth:`g_at` if known."""
        if not self.isobj.any():
            return 1.0
        return self._t_needed(self.g_at(support) if g is None else g, 0.0)

    def _solver(self, rows: np.ndarray, fallback: bool = False, max_iter: int = MAX_ITER):
        """IPOPT on the rows ``rows`` of g (cached by the row set and the options).

        fallback: the second try after a solve that did not converge (see :meth:`solve`):
        exact Hessian instead of the quasi-Newton one, and more iterations (max_iter is that of
        the first try)."""
        import casadi as ca

        key = (rows.tobytes(), fallback, max_iter)
        if key not in self._solvers:
            opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                    "ipopt.tol": 1e-9, "ipopt.acceptable_tol": 1e-6,
                    # these 3-variable NLPs converge in 5-40 iterations; one that runs on is
                    # wandering where the fixed templates no longer hold (the outer loop
                    # rejects such a step anyway), so stop it early (MAX_ITER, PHASE1_MAX_ITER)
                    "ipopt.max_iter": max_iter,
                    "ipopt.mu_strategy": "adaptive",
                    # starts often sit on a bound (the GP seed, a grid corner, the last design);
                    # IPOPT's default push of 1e-2 into the interior costs tens of iterations
                    # to come back (60 -> 11 on design_uncertain's first solve)
                    "ipopt.bound_push": 1e-6, "ipopt.bound_frac": 1e-6,
                    # 3 variables: a quasi-Newton Hessian is cheap and avoids second
                    # derivatives through the whole scenario graph
                    "ipopt.hessian_approximation": "limited-memory",
                    # the KKT systems here have a few hundred rows; MUMPS's default
                    # permutation and scaling before each factorisation (ICNTL(6) = 7) and the
                    # Sherman-Morrison solve of the quasi-Newton update (2 back-solves per
                    # stored pair) cost more than the factorisation itself.  Without the
                    # permutation and with the update as extra rows of one augmented system,
                    # a 4-variable, 100-row test NLP took 1.07 instead of 2.84 ms per
                    # iteration, the 6 problems/ designs 19 % less time in all, and 127
                    # designs (problems/ and 120 random specs) ended with the same statuses
                    # and objectives to 1e-9 (benchmarks/README.md, Machines)
                    "ipopt.mumps_permuting_scaling": 0,
                    "ipopt.limited_memory_aug_solver": "extended"}
            if fallback:
                # L-BFGS can stall near a degenerate optimum (a corner of the bounds with
                # several active rows): on a random spec every phase-2 solve stopped at max_iter
                # 0.006 % above the optimum and the design came out "failed"; the exact Hessian
                # converges there in 29 iterations (tests/test_design.py::test_fallback_solve_
                # reaches...).  Of 55 successful second tries over 120 random specs
                # (benchmarks/fuzz_design.py) 5 needed 100-175 iterations, and the restoration
                # test's needs about 186, hence 200.  Used in phase 2 only (solve(second_try=)):
                # the 120 designs took 51.6 s without second tries, 50.3 s with them in both
                # phases and 47.7 s in phase 2 only (one run each; the phase-1 tries were the
                # cost).  Not the first try: from far starts the exact Hessian is slower.
                # MUMPS keeps its default permutation here: this is the robust try, on the
                # more indefinite KKT systems of the exact Hessian, and it is rare
                opts.update({"ipopt.hessian_approximation": "exact",
                             "ipopt.max_iter": FALLBACK_MAX_ITER,
                             "ipopt.mumps_permuting_scaling": 7})
            idx = np.flatnonzero(rows).tolist()
            nlp = {"x": self._zz, "p": self._Pv, "f": self._zz[-1], "g": self._G[idx]}
            return remember(self._solvers, key, ca.nlpsol("design", "ipopt", nlp, opts), 32)
        return self._solvers[key]

    def _t_needed(self, g: np.ndarray, t: float) -> float:
        """The least epigraph variable that satisfies every objective row at values g."""
        return float(np.max(t - g[self.isobj])) if self.isobj.any() else float(t)

    def _near(self, g: np.ndarray, t: float) -> np.ndarray:
        """Rows that may bind near a point with values g and epigraph variable t: objective
        candidates within WORKING_OBJ of the largest, limits with less than WORKING_MARGIN of
        normalised margin, and every row that is violated."""
        name = np.asarray(self.gname)
        lbg, ubg = np.asarray(self.lbg, float), np.asarray(self.ubg, float)
        isobj = self.isobj
        obj = t - g  # objective rows are t - F / scale >= 0
        # a new array in both branches: keep is updated in place below, and isobj belongs to the
        # shared cache entry (an NLP without objective rows, every scenario blocked on the
        # chamfer, had keep = isobj, so |= turned its violated rows into objective rows for
        # every later use of the cached NLP: a start t of 2.01 instead of 1, another IPOPT path)
        keep = (isobj & (obj >= (1 - WORKING_OBJ) * obj[isobj].max()) if isobj.any()
                else np.zeros_like(isobj))
        if isobj.any():  # and the largest candidate of every scenario
            rows = np.flatnonzero(isobj)
            order = rows[np.lexsort((-obj[rows], self.gscen[rows]))]
            first = np.r_[True, self.gscen[order][1:] != self.gscen[order][:-1]]
            keep[order[first]] = True
        margin = np.minimum(np.where(np.isfinite(ubg), ubg - g, np.inf),
                            np.where(np.isfinite(lbg), g - lbg, np.inf))
        keep |= ~isobj & (margin < WORKING_MARGIN)
        return keep | (name == "model_validity")

    def solve(self, start: dict, radius: float = np.inf, second_try: bool = True,
              max_iter: int = MAX_ITER, backoff: float = FORCE_BACKOFF,
              reuse: bool = True) -> NLPSolution:
        """Solve from ``start``; ``radius`` is a trust region on the scaled design variables
        (log K, L_g / L_ref) around the start.  second_try: after an unconverged IPOPT run,
        run again from the same start with the exact Hessian (:meth:`_solver`) and keep that
        answer if it converged (``NLPSolution.fallbacks`` counts these tries).

        Working set (an exact constraint-generation scheme, not an approximation): IPOPT's
        linear algebra grows with the number of rows and most of the hundreds of peak
        candidates and margins are far from binding, so IPOPT sees only the rows near binding
        at the start (:meth:`_near`).  At its solution every row is evaluated; rows outside the
        set that are violated (or now near binding) join it and IPOPT restarts from there,
        until no row outside the set is violated.  The omitted rows are then inactive with zero
        multipliers, so the point is a KKT point of the full NLP.  On the paper's uncertain
        spec (801 rows) the set holds about 70 rows and an IPOPT solve takes 28 ms instead of
        125 ms.

        Re-solves: without a trust radius an NLP (same templates, same scenario data) that has
        already converged from another start returns that solution, without calling IPOPT,
        when its objective there is no higher than at the given start: it is a KKT point of
        this same NLP (the working set ended with every row met), and IPOPT started on it
        took about 10 iterations to return it (the barrier parameter starts again from
        mu_init), 28 ms each on design_uncertain, where three of six solves were such
        re-solves.  The solution keeps the objective scale it was solved with
        (``NLPSolution.scale``; its multipliers are relative to it, and every use multiplies
        them by it), so its objective and sensitivities in N hold at this NLP's scale too.
        The NLP on fixed templates is smooth but not always convex, so a better given start
        is solved from.  reuse=False: neither take nor keep such a solution (IPOPT from
        ``start``, whatever this NLP solved before, and nothing left for later solves): an
        exploring start's own local optimum (see rcc_opt.design.starts, EDGE_DIP).

        backoff: the force limits are met ``backoff`` (relative) inside them (FORCE_BACKOFF).
        A solve with a back-off that ends locally infeasible (BACKOFF_RETRY) is run once more
        from the same start with the limits as written, and that answer is returned.
        """
        sol = self._solve(start, radius, second_try, max_iter, backoff, reuse)
        if backoff and self.isforce.any() and sol.status in BACKOFF_RETRY:
            sol = self._solve(start, radius, second_try, max_iter, 0.0, reuse)
        return sol

    def _solve(self, start, radius, second_try, max_iter, backoff, reuse=True) -> NLPSolution:
        """:meth:`solve` with the force limits (rows ``isforce``) met ``backoff`` inside."""
        t0 = time.perf_counter()
        p = self.p_all
        key = (self.pval.tobytes(), backoff)
        known_sol = self._solved.get(key) if reuse and not np.isfinite(radius) else None
        known = known_sol.support if known_sol is not None else None
        g0 = self.g_at(start)
        t_start = self.start_t(start, g0)
        if known is not None:
            # the NLP on fixed templates need not be convex: take the earlier solution only when
            # it is no worse (in this NLP's objective) than the point we were asked to start from
            g_known = self.g_at(known)
            t_known = self.start_t(known, g_known)
            if t_known <= t_start * (1 + 1e-9):
                return replace(known_sol, iterations=0, fallbacks=0,
                               time_s=time.perf_counter() - t0)
        z0 = self.z_of(start, t_start * 1.01 + 1e-6)
        lbx, ubx = list(self.lbx), list(self.ubx)
        for k in range(len(self.names)):
            lbx[k] = max(lbx[k], z0[k] - radius)
            ubx[k] = min(ubx[k], z0[k] + radius)
        lbg, ubg = np.array(self.lbg, float), np.array(self.ubg, float)
        ubg[self.isforce] = 1.0 - backoff
        rows = self._near(g0 + self.isobj * z0[-1], z0[-1])  # g at z0: t enters objective rows only
        iters, x0, fallbacks = 0, z0, 0

        def run(s):  # one IPOPT call on the current working set and start
            with keep_interrupts():
                return s(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg[rows], ubg=ubg[rows])

        for rnd in range(WORKING_ROUNDS + 1):
            if rnd == WORKING_ROUNDS:
                rows = np.ones_like(rows)  # still growing after WORKING_ROUNDS: take every row
            solver = self._solver(rows, max_iter=max_iter)
            sol = run(solver)
            st = solver.stats()
            iters += int(st["iter_count"])
            if not converged(st) and second_try:
                # second try from the same start with the exact Hessian; its answer is taken
                # only if it converged (else the first try's status stands and the caller
                # sees a solve that did not converge)
                fb = self._solver(rows, fallback=True)
                sol_fb = run(fb)
                st_fb = fb.stats()
                iters += int(st_fb["iter_count"])
                fallbacks += 1
                if converged(st_fb):
                    sol, st = sol_fb, st_fb
            z = np.array(sol["x"]).ravel()
            gval = np.array(self.gfun(z, p)).ravel()
            bad = ~rows & ((lbg - gval > WORKING_TOL) | (gval - ubg > WORKING_TOL))
            if not bad.any() or rows.all():
                break
            rows = rows | bad | self._near(gval, z[-1])
            x0 = list(z[:-1]) + [self._t_needed(gval, z[-1]) * 1.01 + 1e-9]  # warm, t feasible
        lam_g = np.zeros(len(gval))  # rows outside the working set: inactive, zero multiplier
        lam_g[rows] = np.array(sol["lam_g"]).ravel()
        viol = float(np.max(np.concatenate([[0.0], lbg - gval, gval - ubg])))
        self._last = (z, lam_g)  # the last IPOPT answer in full (tests check its multipliers)
        lam = {}
        for name, l_, gi in zip(self.gname, lam_g, gval):
            lam[name] = lam.get(name, 0.0) + float(l_)
        lam_x = np.array(sol["lam_x"]).ravel()
        # d(objective)/d(bound) of each design variable: log variables -> per unit of K
        bound_sens = {}
        for k, v in enumerate(self.names):
            x = self.support_of(z)[v]
            d = -float(lam_x[k]) * self.scale
            bound_sens[v] = d if v != "Lg" else d / self.Lref
            if v != "Lg":
                bound_sens[v] = d / x
        out = NLPSolution(support=self.support_of(z), objective=float(z[-1]) * self.scale,
                          status=st["return_status"], success=converged(st),
                          iterations=iters, time_s=time.perf_counter() - t0,
                          lam=lam, max_violation=viol, scale=self.scale,
                          d_scenarios=_LazySens(self, z, lam_g), bound_sensitivity=bound_sens,
                          fallbacks=fallbacks)
        if reuse and not np.isfinite(radius) and converged(st):
            self._solved[key] = out
        return out

"""The robust design problem of a spec: design space, uncertainty box, payload sag, constraints.

spec -> RobustProblem.  Everything downstream (the GP seed, the NLP, the worst-case search and
the certification) reads the problem from here, so they all see the same box and constraints.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..caches import remember
from ..model.cases import CaseResults, evaluate_cases
from ..spec import Spec

G_MM_S2 = 9806.65  # standard gravity, mm/s^2
VARIABLES = ("Kx", "Kt", "Lg")
SPEC_KEY = {"Kx": "lateral_stiffness", "Kt": "angular_stiffness", "Lg": "compliance_center"}
UNITS = {"Kx": "N/mm", "Kt": "N mm/rad", "Lg": "mm"}
MEMO_SIZE = 8


@dataclass(frozen=True)
class Scenarios:
    """Points of the uncertainty box: arrays of equal length (mm, rad, -, mm, mm)."""

    eps0: np.ndarray
    theta0: np.ndarray
    mu: np.ndarray
    r: np.ndarray
    R: np.ndarray

    def __len__(self):
        return self.eps0.shape[0]

    @staticmethod
    def single(rec: dict) -> "Scenarios":
        """One scenario from its record {eps0, theta0, mu, r, R} (design/worst.py's Worst)."""
        return Scenarios(*(np.array([rec[k]], float) for k in ("eps0", "theta0", "mu", "r", "R")))

    @staticmethod
    def concat(*items: "Scenarios") -> "Scenarios":
        return Scenarios(*(np.concatenate([getattr(s, k) for s in items])
                           for k in ("eps0", "theta0", "mu", "r", "R")))

    def take(self, idx) -> "Scenarios":
        return Scenarios(*(getattr(self, k)[idx] for k in ("eps0", "theta0", "mu", "r", "R")))

    def unique(self) -> "Scenarios":
        a = np.stack([self.eps0, self.theta0, self.mu, self.r, self.R], axis=1)
        _, idx = np.unique(np.round(a, 12), axis=0, return_index=True)
        return self.take(np.sort(idx))

    def clearance_ratio(self):
        return (self.R - self.r) / self.R  # [4]


@dataclass(frozen=True)
class RobustProblem:
    """A robust RCC design problem in base units (N, mm, rad).

    bounds: (lo, hi) of K_x, K_theta, L_g (lo == hi: fixed).  The box: eps0 in lateral,
    theta0 in angular, friction in mu, and the clearance extremes (largest peg in the smallest
    hole, smallest peg in the largest hole).  payload_force F (N) acts at payload_arm a (mm) above
    the compliance centre; its static sag shifts the errors (see :meth:`sag`).
    """

    spec: Spec
    bounds: dict
    lateral: tuple[float, float]
    angular: tuple[float, float]
    mu: tuple[float, float]
    radii: tuple[tuple[float, float], ...]  # (r, R) clearance extremes
    w: float
    alpha: float
    depth: float
    max_insertion_force: float
    max_contact_force: float | None
    force_direction_error: float | None
    objective: str
    payload_force: float = 0.0
    payload_arm: float = 0.0
    notes: tuple[str, ...] = field(default=())
    # the NLP carries the tilt test of the model's validity (design/nlp.py, scenario_terms):
    # off at first (it costs 20-30 % of a design, and no problems/ design comes near it), on
    # for a second search when the certification finds it violated (design/solve.py, design)
    tilt_rows: bool = False
    # the last few evaluations of one support on a scenario set: the exchange loop asks for the
    # worst value, the margins and the templates of the same point in turn
    _memo: dict = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)
    # per template set of this problem's NLPs (design/nlp.py: DesignNLP), the solutions they
    # found; these die with the problem.  The built NLPs themselves are shared by problems of
    # the same structure (nlp.nlp_structure) in a bounded per-thread cache
    _nlps: dict = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)

    def __getstate__(self):
        # pickled (a design computed in a child process, rcc_opt/cli.py) without its caches:
        # the NLP solutions hold CasADi objects, which do not pickle, and both are rebuilt on use
        return {k: v for k, v in self.__dict__.items() if k not in ("_memo", "_nlps")}

    def __setstate__(self, state):
        object.__setattr__(self, "__dict__", {**state, "_memo": {}, "_nlps": {}})

    @property
    def design_variables(self) -> tuple[str, ...]:
        return tuple(v for v in VARIABLES if self.bounds[v][0] < self.bounds[v][1])

    def fixed(self, v):
        lo, hi = self.bounds[v]
        return lo if lo == hi else None

    def clip(self, support: dict) -> dict:
        """``support`` moved onto the support bounds (a fixed parameter to its value)."""
        return {v: float(np.clip(support[v], *self.bounds[v])) for v in VARIABLES}

    @property
    def lg_max_force_direction(self) -> float | None:
        """Largest L_g at which the force-direction error still slides, or None (no error given).

        [69] with lambda = 1: tan(phi) = 1/(L_g/r - 2 mu) >= tan(phi_err), i.e. L_g <= r (2 mu +
        cot phi_err); the smallest peg radius and the least friction bind (tan(phi) falls with
        L_g/r and rises with mu).  Where 1/mu binds instead ([61]) the bound is not needed; the
        precheck rejects phi_err >= atan(1/mu_max) outright.  [60]'s other branch bounds L_g
        below: :attr:`lg_min_force_direction`."""
        phi = self.force_direction_error
        if phi is None or phi <= 0:
            return None
        r_min = min(r for r, _ in self.radii)
        return r_min * (2 * min(self.mu) + 1 / np.tan(phi))

    @property
    def lg_min_force_direction(self) -> float | None:
        """Smallest L_g at which the force-direction error still slides, or None (no bound).

        [60]'s other branch (jamming_angle): below L_g = mu r, tan(phi) = 1/(2 mu - L_g/r) at
        lambda = 1, so sliding needs L_g >= r (2 mu - cot phi_err); it binds for phi_err >
        atan(1/(2 mu)) (68 deg at mu = 0.2).  The largest peg radius and the largest friction
        bind.  None where the bound is <= 0 (every L_g >= 0 meets it)."""
        phi = self.force_direction_error
        if phi is None or phi <= 0:
            return None
        lmin = max(r for r, _ in self.radii) * (2 * max(self.mu) - 1 / np.tan(phi))
        return float(lmin) if lmin > 0 else None

    def lg_range(self) -> tuple[float, float]:
        """The L_g bounds narrowed to the force direction's bounds [60], [69] where they bind
        (outside them every support fails force_direction, so grids, start spacing and the
        NLP's clipping stop there); an empty intersection gives the nearer bound (the precheck
        says so)."""
        lo, hi = self.bounds["Lg"]
        lmax, lmin = self.lg_max_force_direction, self.lg_min_force_direction
        if lmax is not None:
            hi = min(hi, max(lo, lmax))
        if lmin is not None:
            lo = max(lo, min(hi, lmin))
        return lo, hi

    # -- payload sag ---------------------------------------------------------------------------
    def sag(self, Kx, Kt, Lg):
        """Static deflection of the support under the payload: (tip shift mm, tilt rad).

        A lateral load F at height a above the compliance centre deflects the centre by F/K_x
        and tilts the body by F a/K_theta (top toward the load); the tip, L_g below the centre,
        moves by F/K_x - L_g F a / K_theta.  Linear springs: the sag superposes on the initial
        errors (eps0, theta0), so the insertion starts from the shifted pose.  The load's
        direction is +x (gravity's lateral component, or the given acceleration's sign).
        """
        F, a = self.payload_force, self.payload_arm
        tilt = F * a / Kt
        return F / Kx - Lg * tilt, tilt

    # -- the box -----------------------------------------------------------------------------
    def corner_scenarios(self) -> Scenarios:
        """Box corners and edge midpoints, at both friction and both clearance extremes."""
        (e0, e1), (t0, t1) = self.lateral, self.angular
        pts = {(e, t) for e in (e0, e1) for t in (t0, t1)}
        pts |= {(e, 0.5 * (t0 + t1)) for e in (e0, e1)} | {(0.5 * (e0 + e1), t) for t in (t0, t1)}
        return self._product(np.array(sorted(pts)))

    def grid_scenarios(self, n: int = 41) -> Scenarios:
        """An n x n grid over (eps0, theta0) at both friction and both clearance extremes."""
        e = np.linspace(*self.lateral, n)
        t = np.linspace(*self.angular, n)
        E, T = np.meshgrid(e, t, indexing="ij")
        return self._product(np.stack([E.ravel(), T.ravel()], axis=1))

    def _product(self, et: np.ndarray) -> Scenarios:
        """Every (eps0, theta0) row of ``et`` at every friction and clearance extreme, in that
        order: for each point, each friction, each (r, R)."""
        combos = np.array([(m, r, R) for m in sorted(set(self.mu))
                           for (r, R) in dict.fromkeys(self.radii)], float)
        et = np.asarray(et, float).reshape(-1, 2)
        k, n = len(combos), len(et)
        return Scenarios(np.repeat(et[:, 0], k), np.repeat(et[:, 1], k),
                         *(np.tile(combos[:, j], n) for j in range(3)))

    # -- numeric evaluation ------------------------------------------------------------------
    def evaluate(self, support: dict, sc: Scenarios) -> CaseResults:
        """Closed-form results of every scenario for a support (sag included).

        Results of a scalar support are memoised (last MEMO_SIZE calls, keyed by the support's
        values and the scenario arrays' bytes); callers treat CaseResults as read-only."""
        Kx, Kt, Lg = support["Kx"], support["Kt"], support["Lg"]
        key = None
        if all(np.ndim(v) == 0 for v in (Kx, Kt, Lg)):
            key = self._memo_key(support, sc)
            hit = self._memo.get(key)
            if hit is not None:
                return hit
        res = self._evaluate(Kx, Kt, Lg, sc)
        if key is not None:
            remember(self._memo, key, res, MEMO_SIZE)
        return res

    @staticmethod
    def _memo_key(support: dict, sc: Scenarios) -> tuple:
        return (float(support["Kx"]), float(support["Kt"]), float(support["Lg"]),
                *(getattr(sc, f).tobytes() for f in ("eps0", "theta0", "mu", "r", "R")))

    def prime(self, support: dict, sc: Scenarios, res: CaseResults) -> None:
        """Memoise ``res`` as :meth:`evaluate`'s result of the scalar ``support`` on ``sc``: the
        rows of a vectorised evaluation of many supports (design/screen.py, the multi-start's
        screen), which are bitwise those of evaluating the support alone (each case is
        computed elementwise; tests/test_design.py checks it)."""
        remember(self._memo, self._memo_key(support, sc), res, MEMO_SIZE)

    def _evaluate(self, Kx, Kt, Lg, sc: Scenarios) -> CaseResults:
        de, dt = self.sag(Kx, Kt, Lg)
        return evaluate_cases(r=sc.r, R=sc.R, chamfer_width=self.w, chamfer_angle=self.alpha,
                              depth=self.depth, mu=sc.mu, Kx=Kx, Kt=Kt, Lg=Lg, eps0=sc.eps0 + de,
                              theta0=sc.theta0 + dt, max_insertion_force=self.max_insertion_force)

    def objective_values(self, res: CaseResults) -> np.ndarray:
        if self.objective == "peak_insertion_force":
            return res.peak_insertion_force
        return res.peak_contact_force

    def margins(self, res: CaseResults, support: dict) -> dict:
        """Per-scenario margins of every constraint (>= 0 satisfied), in the constraint's unit."""
        p = res.frame
        m = {
            # [51], exactly eps0' < w; nan (not crossed) where the chamfer locks
            "chamfer_crossed": np.where(res.chamfer_crossed, p.w - p.eps0p, -np.abs(p.w - p.eps0p)),
            # [49]: two-point contact may not begin shallower than mu d
            "no_wedging": self._wedge_margin(res),
            # [55], [56]: the insertion force needed never exceeds the machine's force
            # (a case that does not cross the chamfer fails chamfer_crossed, not this one)
            "insertion_force": np.where(res.chamfer_crossed, self.max_insertion_force
                                        - res.peak_insertion_force, self.max_insertion_force),
            "model_validity": np.where(res.model_valid, 1.0, -1.0),
        }
        m["chamfer_crossed"] = np.where(p.e <= p.cR, p.w + p.cR - p.e, m["chamfer_crossed"])
        if self.max_contact_force is not None:
            m["contact_force_limit"] = np.where(res.chamfer_crossed, self.max_contact_force
                                                - res.peak_contact_force, self.max_contact_force)
        if self.force_direction_error is not None:
            m["force_direction"] = res.jamming_angle - self.force_direction_error
        return m

    @staticmethod
    def _wedge_margin(res: CaseResults) -> np.ndarray:
        seg = res.segments
        from ..model.configurations import TWO, TWO_REV

        is2 = (seg.code == TWO) | (seg.code == TWO_REV)
        start = np.where(is2, seg.start, np.inf).min(axis=1)
        lw = res.frame.mu * res.frame.d
        return np.where(np.isfinite(start), start - lw, res.depth)


UNIT_OF = {"chamfer_crossed": "mm", "no_wedging": "mm", "insertion_force": "N",
           "model_validity": "-", "contact_force_limit": "N", "force_direction": "rad"}


def build_problem(spec: Spec, tilt_rows: bool = False) -> RobustProblem:
    """The robust problem of a spec (tilt_rows: see RobustProblem.tilt_rows)."""
    bounds = {v: (getattr(spec, SPEC_KEY[v]).lo, getattr(spec, SPEC_KEY[v]).hi) for v in VARIABLES}
    radii = spec.clearance_radii  # smallest, largest clearance
    F = a = 0.0
    if spec.payload is not None:
        pl = spec.payload
        acc = (G_MM_S2 * np.sin(pl.orientation) if pl.orientation is not None
               else pl.lateral_acceleration)
        F = pl.mass * acc / 1000.0  # kg mm/s^2 -> N
        a = pl.com_distance
    return RobustProblem(
        spec=spec, bounds=bounds, lateral=spec.lateral_error.as_tuple(),
        angular=spec.angular_error.as_tuple(), mu=spec.friction.as_tuple(), radii=radii,
        w=spec.chamfer_width, alpha=spec.chamfer_angle, depth=spec.depth,
        max_insertion_force=spec.max_insertion_force, max_contact_force=spec.max_contact_force,
        force_direction_error=spec.force_direction_error, objective=spec.objective,
        payload_force=float(F), payload_arm=float(a), tilt_rows=tilt_rows)

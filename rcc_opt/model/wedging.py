"""Wedging severity: how far a wedged peg can be forced into the hole (Whitney 1982, sec. 7).

A wedged peg pushed down with axial force ``Fz`` loads each of its two contacts with a
normal force ``Q`` [85]-[87]. Each contact is modelled as a Hertz point contact between
the hole wall and the peg's corner, following the procedure of Harris (1966), *Rolling
Bearing Analysis*, ch. 6; the elastic approach ``delta`` at a contact lets the peg advance
``Delta = delta / theta`` [88].

Equations (numbers in brackets are Whitney's):

- ``Fz = 2 f1 (mu + theta/2)`` [85], ``Q = f1`` [86]  ->  ``Q = Fz / (2 (mu + theta/2))``;
  for ``theta << mu``, ``Q ~ Fz / (2 mu)`` [87].
- hole (body II): principal curvatures ``-1/R`` (concave, in the plane of the hole's
  cross-section) and ``0`` (along the hole axis) [89], [90];
  peg corner (body I): ``1/r`` (the corner circle, same plane) and ``1/(beta r)`` (the
  rounded edge, in the axial plane), ``beta << 1`` [91], [92]. (The OCR of [91] reads
  ``1/D``; the corner circle of the peg has radius ``r``.)
- Harris: curvature sum ``S = rho_I1 + rho_I2 + rho_II1 + rho_II2``, curvature difference
  ``F(rho) = |(rho_I1 - rho_I2) + (rho_II1 - rho_II2)| / S``; the ellipse ratio
  ``kappa = a/b`` solves ``F(rho) = ((kappa^2 + 1) E(e) - 2 K(e)) / ((kappa^2 - 1) E(e))``
  with ``e^2 = 1 - 1/kappa^2`` and ``K``, ``E`` the complete elliptic integrals; then
  ``a* = (2 kappa^2 E / pi)^(1/3)``, ``b* = (2 E / (pi kappa))^(1/3)``,
  ``delta* = (2 K / pi) (pi / (2 kappa^2 E))^(1/3)`` and, with
  ``eta = (1 - nu_I^2)/E_I + (1 - nu_II^2)/E_II``,
  ``a = a* (3 Q eta / (2 S))^(1/3)``, ``b = b* (3 Q eta / (2 S))^(1/3)``,
  ``delta = delta* (S/2) (3 Q eta / (2 S))^(2/3)``, ``p_max = 3 Q / (2 pi a b)``.
  For steel (E = 207 GPa, nu = 0.3) these are Harris's
  ``a = 0.0236 a* (Q/S)^(1/3)`` and ``delta = 2.79e-4 delta* Q^(2/3) S^(1/3)`` (N, mm).
  ``kappa`` is found numerically (bisection on ``ln kappa``, elliptic integrals by the
  arithmetic-geometric mean), not read from Harris's chart.

Reproducing Table 1
-------------------
Table 1 (mu = 0.2, r = 6.35 mm, R = 6.35635 mm, beta = 1e-2, theta = 5e-3, steel) uses
``Q = Fz/(2 mu)`` [87] exactly, with Fz = 4.45 N per lbf (its Q cells 5562.5 N and 11125 N
are 1250 and 2500 lbf times 4.45). For this geometry ``F(rho) = 0.99998`` (``kappa = 844``),
far beyond the end of Harris's chart, and the paper's ``delta`` is
``PAPER_DELTA_FACTOR = 1.467`` times the textbook Harris value with E = 207 GPa, nu = 0.3:

- ``calibration="harris"`` (default): the textbook procedure above.
- ``calibration="paper"``: ``delta`` (and so ``Delta``) multiplied by 1.467, the geometric
  mean of table/Harris over the delta column and over ``theta * Delta``. Equivalent for
  ``delta`` to an effective modulus E = 207 GPa / 1.467^1.5 = 116.5 GPa (``delta`` scales
  as ``E^(-2/3)``), or to reading ``delta*`` at ``F(rho) = 0.99993`` instead of 0.99998; the
  table cannot tell these apart because it prints no semi-axes or pressure, so the factor
  is applied to ``delta`` only and ``a``, ``b``, ``p_max`` stay Harris's. (1.467 is also
  within 0.2 % of pi^(1/3) = 1.4646; nothing in the paper says a pi was dropped.)
  Agreement with ``TABLE1``: Delta column within 0.9 % on every row; delta column within
  3.3 % (rows 1, 3, 4 within 0.8 %; the printed 4.57e-3 and 3.56e-2 disagree with their own
  Delta cells, which give theta * Delta = 4.67e-3 and 3.455e-2, by 2.2 % and 3.0 %).

Validity: Whitney calls the Hertz model "not totally appropriate". For Table 1 the contact
ellipse is extremely long (a/b = 844): a = 3.5 mm at 44.5 N and 16 mm at 4450 N, against a
peg radius of 6.35 mm, so the half-space assumption fails at the larger loads; p_max runs
from 3.7 to 17 GPa (Harris), well past yield ("quite high stresses may occur").
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "LBF_TO_N_PAPER",
    "PAPER_DELTA_FACTOR",
    "TABLE1",
    "TABLE1_INPUTS",
    "hertz_coefficients",
    "hertz_point_contact",
    "wedging_severity",
]

#: Factor on the Harris approach ``delta`` that reproduces Whitney's Table 1 (see module doc).
PAPER_DELTA_FACTOR = 1.467

#: Newtons per pound-force used by the paper to convert Table 1 (Q = 1250 lbf -> 5562.5 N).
LBF_TO_N_PAPER = 4.45

#: Inputs of Table 1 (Whitney 1982, sec. 7), N and mm.
TABLE1_INPUTS = {
    "mu": 0.2,
    "r": 6.35,
    "R": 6.35635,  # c = 1e-3
    "beta": 1e-2,
    "theta": 5e-3,  # c / mu
    "E": 207000.0,  # steel, MPa
    "nu": 0.3,
}

#: Whitney (1982) Table 1 "Results of wedging analysis", as printed. ``None`` marks cells the
#: OCR lost (F_z and Q of the first three rows). ``Fz_lbf`` is the nominal load of each row
#: (the text gives 10, 50, 100, 500, 1000 lbf); ``Fz_N`` and ``Q_N`` are the printed cells.
#: Printed inconsistencies kept as printed: Fz 2222 (Q/2.5 = 2225 = 500 lbf * 4.45), and
#: delta 4.57e-3 and 3.56e-2, against theta * Delta = 4.67e-3 and 3.455e-2.
TABLE1 = {
    "Fz_lbf": (10.0, 50.0, 100.0, 500.0, 1000.0),
    "Fz_N": (None, None, None, 2222.0, 4450.0),
    "Q_N": (None, None, None, 5562.5, 11125.0),
    "delta_mm": (1.6e-3, 4.57e-3, 7.36e-3, 2.16e-2, 3.56e-2),
    "Delta_mm": (0.32, 0.934, 1.47, 4.34, 6.91),
}

_CALIBRATIONS = {"harris": 1.0, "paper": PAPER_DELTA_FACTOR}

# ln(kappa) bracket for the bisection: kappa = e^60 gives 1 - F(rho) ~ 1e-50.
_LN_KAPPA_MAX = 60.0
_BISECTION_STEPS = 200
_AGM_STEPS = 40


def _elliptic_from_ln_kappa(t):
    """Complete elliptic integrals for ellipse ratio ``kappa = exp(t)`` (``t >= 0``).

    Modulus ``e^2 = m = 1 - 1/kappa^2``; complementary modulus ``1/kappa``. Returns
    ``K``, ``E`` and ``one_minus_F = 1 - F(rho) = 2 (K - E) / ((kappa^2 - 1) E)``, the last
    written without cancellation (``K - E = K * S`` with the AGM sum ``S``), so that
    contacts with ``F(rho)`` within 1e-12 of 1 are still resolved.
    """
    t = np.asarray(t, dtype=float)
    a = np.ones_like(t)
    b = np.exp(-t)  # complementary modulus k' = 1/kappa
    c2 = -np.expm1(-2.0 * t)  # c_0^2 = m = 1 - k'^2
    s = 0.5 * c2  # sum_n 2^(n-1) c_n^2
    w = 0.5
    for _ in range(_AGM_STEPS):
        a_next = 0.5 * (a + b)
        b = np.sqrt(a * b)
        c2 = c2 * c2 / (16.0 * a_next * a_next)  # c_{n+1} = c_n^2 / (4 a_{n+1})
        a = a_next
        w *= 2.0
        s = s + w * c2
    K = np.pi / (2.0 * a)
    E = K * (1.0 - s)
    with np.errstate(invalid="ignore", divide="ignore"):
        one_minus_F = np.where(
            t > 0.0, 2.0 * s / (np.expm1(2.0 * t) * (1.0 - s)), 1.0
        )
    return K, E, one_minus_F


def hertz_coefficients(curvature_difference):
    """Harris's dimensionless contact coefficients from the curvature difference F(rho).

    Solves ``F(rho) = ((kappa^2 + 1) E - 2 K) / ((kappa^2 - 1) E)`` for the ellipse ratio
    ``kappa = a/b >= 1`` by bisection on ``ln kappa`` (Harris 1966, ch. 6), then
    ``a* = (2 kappa^2 E / pi)^(1/3)``, ``b* = (2 E / (pi kappa))^(1/3)``,
    ``delta* = (2 K / pi) (pi / (2 kappa^2 E))^(1/3)``.

    Parameters
    ----------
    curvature_difference : float or array, in [0, 1)
        F(rho). 0 is a circular contact (a* = b* = delta* = 1); 1 is a line contact, which
        this point-contact model cannot treat.

    Returns
    -------
    dict with ``kappa``, ``a_star``, ``b_star``, ``delta_star``, ``K``, ``E`` (floats or
    arrays shaped like the input; all dimensionless).
    """
    F = np.asarray(curvature_difference, dtype=float)
    if np.any(~np.isfinite(F)) or np.any(F < 0.0) or np.any(F >= 1.0):
        raise ValueError(
            f"curvature difference F(rho) must lie in [0, 1), got {curvature_difference!r}; "
            "F(rho) = 1 is a line contact (e.g. parallel cylinders), outside point-contact Hertz"
        )
    target = np.log1p(-F)  # ln(1 - F); 1 - F(kappa) falls monotonically from 1 to 0
    lo = np.zeros_like(F)
    hi = np.full_like(F, _LN_KAPPA_MAX)
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        _, _, omf = _elliptic_from_ln_kappa(mid)
        too_round = np.log(omf) > target  # 1 - F(mid) too large: kappa must grow
        lo = np.where(too_round, mid, lo)
        hi = np.where(too_round, hi, mid)
    t = 0.5 * (lo + hi)
    t = np.where(F == 0.0, 0.0, t)
    K, E, _ = _elliptic_from_ln_kappa(t)
    kappa = np.exp(t)
    a_star = np.cbrt(2.0 * kappa**2 * E / np.pi)
    b_star = np.cbrt(2.0 * E / (np.pi * kappa))
    delta_star = (2.0 * K / np.pi) * np.cbrt(np.pi / (2.0 * kappa**2 * E))
    out = {"kappa": kappa, "a_star": a_star, "b_star": b_star,
           "delta_star": delta_star, "K": K, "E": E}
    if F.ndim == 0:
        out = {k: float(v) for k, v in out.items()}
    return out


def hertz_point_contact(Q, rho_I1, rho_I2, rho_II1, rho_II2, E=207000.0, nu=0.3):
    """Hertz point contact of two bodies of the same material, by Harris's procedure.

    Curvatures are signed (convex positive, concave negative); ``rho_I1`` and ``rho_II1``
    lie in one principal plane, ``rho_I2`` and ``rho_II2`` in the other (Harris 1966, ch. 6).

    - curvature sum ``S = rho_I1 + rho_I2 + rho_II1 + rho_II2``
    - curvature difference ``F(rho) = |(rho_I1 - rho_I2) + (rho_II1 - rho_II2)| / S``
    - ``kappa``, ``a*``, ``b*``, ``delta*`` from :func:`hertz_coefficients`
    - ``eta = 2 (1 - nu^2) / E``; ``a = a* (3 Q eta/(2 S))^(1/3)``,
      ``b = b* (3 Q eta/(2 S))^(1/3)``, ``delta = delta* (S/2) (3 Q eta/(2 S))^(2/3)``,
      ``p_max = 3 Q / (2 pi a b)``.

    For a sphere of radius R_s on a flat this is the closed-form Hertz result
    ``delta = (9 Q^2 / (16 E*^2 R_s))^(1/3)``, ``E* = E / (2 (1 - nu^2))``.

    Parameters
    ----------
    Q : float or array, N
        Normal contact load (>= 0).
    rho_I1, rho_I2, rho_II1, rho_II2 : float, 1/mm
        Principal curvatures of bodies I and II.
    E : float, MPa (N/mm^2)
        Young's modulus of both bodies (default steel, 207000).
    nu : float
        Poisson's ratio of both bodies (default 0.3).

    Returns
    -------
    dict with ``a``, ``b`` (semi-major and semi-minor axes, mm), ``delta`` (approach of the
    two bodies, mm), ``p_max`` (maximum contact pressure, MPa), and the intermediate
    ``sum_rho`` (1/mm), ``F_rho``, ``kappa``, ``a_star``, ``b_star``, ``delta_star``.
    """
    rho = [float(x) for x in (rho_I1, rho_I2, rho_II1, rho_II2)]
    s1 = rho[0] + rho[2]  # plane 1
    s2 = rho[1] + rho[3]  # plane 2
    if not (s1 >= 0.0 and s2 >= 0.0 and s1 + s2 > 0.0):
        raise ValueError(
            "the bodies do not form a point contact: the curvature sums per principal plane "
            f"must be >= 0 and not both 0, got rho_I1 + rho_II1 = {s1!r} 1/mm and "
            f"rho_I2 + rho_II2 = {s2!r} 1/mm (a concave body must be flatter than the "
            "convex one it holds)"
        )
    if E <= 0.0 or not (-1.0 < nu < 0.5):
        raise ValueError(f"need E > 0 and -1 < nu < 0.5, got E={E!r}, nu={nu!r}")
    Q_arr = np.asarray(Q, dtype=float)
    if np.any(Q_arr < 0.0):
        raise ValueError(f"contact load Q must be >= 0 N, got {Q!r}")
    sum_rho = s1 + s2
    # 1 - F(rho) = 2 min(s1, s2) / S exactly; F(rho) computed this way keeps nearly
    # conformal contacts (F -> 1) accurate.
    F_rho = 1.0 - 2.0 * min(s1, s2) / sum_rho
    coef = hertz_coefficients(F_rho)
    eta = 2.0 * (1.0 - nu**2) / E
    scale = np.cbrt(1.5 * Q_arr * eta / sum_rho)
    a = coef["a_star"] * scale
    b = coef["b_star"] * scale
    delta = coef["delta_star"] * 0.5 * sum_rho * scale**2
    with np.errstate(invalid="ignore", divide="ignore"):
        p_max = np.where(Q_arr > 0.0, 1.5 * Q_arr / (np.pi * a * b), 0.0)
    out = {"a": a, "b": b, "delta": delta, "p_max": p_max}
    if Q_arr.ndim == 0:
        out = {k: float(v) for k, v in out.items()}
    out.update(sum_rho=sum_rho, F_rho=F_rho, kappa=coef["kappa"], a_star=coef["a_star"],
               b_star=coef["b_star"], delta_star=coef["delta_star"])
    return out


def wedging_severity(Fz, *, mu, r, R, beta, theta, E=207000.0, nu=0.3, exact_q=False,
                     calibration="harris"):
    """Contact load, elastic approach and forced advance of a wedged peg (Whitney 1982, sec. 7).

    - contact load ``Q = Fz / (2 (mu + theta/2))`` [85], [86] if ``exact_q``, else
      ``Q = Fz / (2 mu)`` [87] (what Table 1 uses);
    - Hertz contact (:func:`hertz_point_contact`) of the hole, curvatures ``-1/R`` and ``0``
      [89], [90], with the peg corner, ``1/r`` and ``1/(beta r)`` [91], [92]: approach
      ``delta``;
    - advance of the peg ``Delta = delta / theta`` [88].

    With ``calibration="paper"`` and the Table 1 inputs (``TABLE1_INPUTS``, Fz = 4.45 N per
    lbf) this reproduces Table 1: Delta within 0.9 %, delta within 3.3 % (see module doc).

    Parameters
    ----------
    Fz : float or array, N
        Axial insertion force (>= 0).
    mu : float
        Friction coefficient (> 0).
    r, R : float, mm
        Peg and hole radius, ``R > r``.
    beta : float
        Corner sharpness: the peg edge is rounded to radius ``beta r`` (``0 < beta << 1``).
    theta : float, rad
        Peg tilt when wedged (> 0); in Table 1 the wedging angle c/mu.
    E : float, MPa
        Young's modulus of peg and hole (default steel 207000).
    nu : float
        Poisson's ratio (default 0.3).
    exact_q : bool
        Use [85] instead of the approximation [87].
    calibration : {"harris", "paper"}
        "harris": textbook Harris procedure. "paper": ``delta`` and ``Delta`` times
        ``PAPER_DELTA_FACTOR`` = 1.467, which reproduces Table 1 (``a``, ``b``, ``p_max``
        unchanged).

    Returns
    -------
    dict with ``Q`` (N), ``delta`` (mm), ``Delta`` (mm), ``a``, ``b`` (mm), ``p_max`` (MPa)
    shaped like ``Fz``, and the scalars ``F_rho``, ``kappa``, ``a_star``, ``b_star``,
    ``delta_star``, ``sum_rho`` (1/mm), ``delta_factor``, ``calibration``.
    """
    if calibration not in _CALIBRATIONS:
        raise ValueError(
            f"calibration must be one of {sorted(_CALIBRATIONS)}, got {calibration!r}"
        )
    if not (mu > 0.0 and theta > 0.0 and 0.0 < beta and r > 0.0 and R > r):
        raise ValueError(
            "need mu > 0, theta > 0, beta > 0 and R > r > 0, got "
            f"mu={mu!r}, theta={theta!r}, beta={beta!r}, r={r!r}, R={R!r}"
        )
    Fz_arr = np.asarray(Fz, dtype=float)
    if np.any(Fz_arr < 0.0):
        raise ValueError(f"insertion force Fz must be >= 0 N, got {Fz!r}")
    if exact_q:
        Q = Fz_arr / (2.0 * (mu + 0.5 * theta))  # Whitney (1982) eqs. 85, 86
    else:
        Q = Fz_arr / (2.0 * mu)  # Whitney (1982) eq. 87
    # Body I = peg corner [91], [92]; body II = hole [89], [90]. Plane 1 holds the hole's
    # cross-section (peg corner circle 1/r against hole -1/R), plane 2 the axial section.
    contact = hertz_point_contact(Q, 1.0 / r, 1.0 / (beta * r), -1.0 / R, 0.0, E=E, nu=nu)
    factor = _CALIBRATIONS[calibration]
    delta = factor * np.asarray(contact["delta"])  # departure: Table 1 calibration
    Delta = delta / theta  # Whitney (1982) eq. 88
    out = {"Q": Q, "delta": delta, "Delta": Delta, "a": np.asarray(contact["a"]),
           "b": np.asarray(contact["b"]), "p_max": np.asarray(contact["p_max"])}
    if Fz_arr.ndim == 0:
        out = {k: float(v) for k, v in out.items()}
    out.update({k: contact[k] for k in
                ("F_rho", "kappa", "a_star", "b_star", "delta_star", "sum_rho")})
    out["delta_factor"] = factor
    out["calibration"] = calibration
    return out

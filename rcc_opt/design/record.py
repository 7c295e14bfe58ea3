"""The `design.json` document of a DesignResult (field names are the public contract)."""
from __future__ import annotations

import math

from .. import __version__
from ..evaluate import Support
from .problem import Scenarios
from .solve import DesignResult
from .worst import violated


def _f(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def status_detail(status: str, message: str) -> str:
    """The message without its leading "<status>:" (e.g. "optimal: certified on the dense grid"
    -> "certified on the dense grid"), for texts that print the status beside it."""
    if message.startswith(status + ":"):
        return message[len(status) + 1:].strip()
    return message


def worst_case_name(certified: bool) -> str:
    """What the texts call a design's worst case: "certified worst case", or, for a support
    whose certification found violations (a failed design), "worst case found"."""
    return "certified worst case" if certified else "worst case found"


def support_word(certified: bool, fixed: bool = False) -> str:
    """How the texts qualify the design's support: "chosen", or, for a failed design that
    violates the box, "found" ("given" where every support value is fixed in the spec: the
    user's support, not one the search found)."""
    return "chosen" if certified else "given" if fixed else "found"


def support_name(certified: bool, fixed: bool = False) -> str:
    """What the texts call the design's support (see :func:`support_word`)."""
    w = support_word(certified, fixed)
    return "support found" if w == "found" else f"{w} support"


def support_record(s: dict | None) -> dict | None:
    return None if s is None else Support(s["Kx"], s["Kt"], s["Lg"]).record()


def worst_case_record(result: DesignResult) -> dict | None:
    """The certified worst case, re-evaluated at the design for its full record."""
    if result.support is None or result.worst is None:
        return None
    w = result.worst.scenario
    res = result.problem.evaluate(result.support, Scenarios.single(w))
    return {"eps0_mm": w["eps0"], "theta0_rad": w["theta0"], "mu": w["mu"],
            "clearance_ratio": (w["R"] - w["r"]) / w["R"],
            "peak_contact_force_N": _f(res.peak_contact_force[0]),
            "peak_insertion_force_N": _f(res.peak_insertion_force[0]),
            "configurations": res.configurations(0)}


def exact_check_record(result: DesignResult) -> dict | None:
    """design.json's ``exact_check``: the exact-geometry re-run of the certified worst case
    (rcc_opt.verify.exact_record), None without a design."""
    if result.support is None or result.worst is None or not result.worst.scenario:
        return None
    from .. import verify

    return {k: (_f(v) if isinstance(v, float) else v)
            for k, v in verify.exact_record(result.problem, result.support,
                                            result.worst.scenario).items()}


#: the note of a design run with nothing to choose (printed by `design`, kept in design.json)
FIXED_SUPPORT_NOTE = ("every support value (K_x, K_theta, L_g) is fixed in the spec: nothing to "
                      "choose, so this certifies the given support over the error box; "
                      "`evaluate` lists its cases")


def design_notes(spec) -> list[str]:
    """design.json's ``notes``: what parsing the spec assumed (an angle without a unit, printed
    on stderr as it is read) and, where every support value is fixed, FIXED_SUPPORT_NOTE."""
    return [*spec.notes, *([] if spec.design_variables else [FIXED_SUPPORT_NOTE])]


def design_record(result: DesignResult, exact=exact_check_record) -> dict:
    """The design.json document of ``result``.  exact: a callable giving its ``exact_check``
    from ``result`` (the command line passes one that takes it from a child process)."""
    pb = result.problem
    obj_unit = "N"
    cert = None
    if result.worst is not None and result.support is not None:
        mus, nc = sorted(set(pb.mu)), len(set(pb.radii))
        cert = {"grid": f"{result.worst.grid} (eps0, theta0) x friction "
                        + (f"{mus[0]:g} (fixed)" if len(mus) == 1 else " and ".join(f"{m:g}" for m in mus))
                        + (" x the fixed clearance" if nc == 1 else f" x {nc} clearance extremes")
                        + ", + local polish",
                "points": result.worst.n,
                "worst_peak_contact_force_N": None, "worst_value": _f(result.worst.value),
                "violations": [{"name": k, "margin": m} for k, (m, _) in violated(result.worst.margins).items()],
                # the exact friction-cone test beside the paper's criterion (reported, not imposed)
                "wedging_exact_points": result.worst.wedging_exact}
    wc = worst_case_record(result)
    if cert is not None and wc is not None:
        cert["worst_peak_contact_force_N"] = (wc["peak_contact_force_N"]
                                              if pb.objective == "peak_contact_force" else None)
        if cert["worst_peak_contact_force_N"] is None:
            res = pb.evaluate(result.support, pb.grid_scenarios(41))
            cert["worst_peak_contact_force_N"] = _f(float(np.nanmax(res.peak_contact_force)))
    seed = result.seed
    return {
        "status": result.status,
        "message": result.message,
        "support": support_record(result.support),
        "objective": {"name": pb.objective, "value": _f(result.objective), "unit": obj_unit},
        "worst_case": wc,
        "constraints": [{k: (_f(v) if k in ("margin", "sensitivity") else v) for k, v in c.items()}
                        for c in result.constraints],
        "sensitivities": result.sensitivities,
        "seed": {"support": seed.get("support"), "objective": _f(seed.get("objective")),
                 "status": seed.get("status"), "time_s": _f(seed.get("time_s")),
                 "bound": seed.get("bound"),
                 "gap": (None if seed.get("objective") is None or result.objective is None
                         else _f(seed["objective"] - result.objective))},
        "solver": {k: (_f(v) if isinstance(v, float) else v) for k, v in result.solver.items()},
        "certification": cert,
        "exact_check": exact(result),
        "notes": design_notes(pb.spec),
        "spec_sha256": pb.spec.sha256,
        "version": __version__,
    }


import numpy as np  # noqa: E402  (used above inside functions)

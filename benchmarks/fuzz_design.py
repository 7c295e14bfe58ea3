"""Robust design on random specs: statuses, IPOPT second tries, closed forms against exact geometry.

    python benchmarks/fuzz_design.py                  # 60 specs, seed 0
    python benchmarks/fuzz_design.py --count 120 --seed 3
    python benchmarks/fuzz_design.py --rich           # with the optional spec features

Draws design specs from a box of plausible insertions (hole diameter 3-40 mm, clearance ratio
1e-4 to 5e-3, chamfer 0.3-3 mm at 25-60 deg, friction 0.05-0.35, lateral error 10-100 % of the
chamfer width, angular error 5-90 % of the wedging angle c/mu [50], depth 0.5-3 D, the support
bounds of problems/design_paper.toml), designs each and prints:
- the status counts ("failed": a design whose search did not end on a converged solve; its
  message says why) and every non-optimal design with its message;
- IPOPT solves that stopped unconverged, and the exact-Hessian second tries
  (`solver.fallbacks` of design.json);
- for every optimal design, the exact-geometry check of its certified worst case (the design
  report's check, rcc_opt.verify.exact_record, as in design.json): same configuration
  sequence, relative differences of the peak forces, the designs it warns about;
- the design time (median, max) and every design slower than SLOW_S.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rcc_opt.design.solve import design  # noqa: E402
from rcc_opt.spec import SpecError, parse_spec  # noqa: E402
from rcc_opt.verify import exact_record  # noqa: E402


SLOW_S = 5.0  # designs slower than this are listed by name


def random_spec(rng, k: int, rich: bool = False) -> dict:
    """One random design spec (a parsed-TOML dict).  rich: each optional feature with
    probability 0.3: friction and diameter bands, an asymmetric error box, a payload, the
    insertion-force objective, a force-direction error, a contact-force limit, a fixed support
    parameter."""
    D = rng.uniform(3, 40)
    c = 10 ** rng.uniform(-4, -2.3)  # clearance ratio (D - d) / D
    w = rng.uniform(0.3, 3.0)
    mu = rng.uniform(0.05, 0.35)
    lat = rng.uniform(0.1, 1.0) * w
    ang = math.degrees(rng.uniform(0.05, 0.9) * c / mu)
    raw = {
        "name": f"fuzz{k}",
        "peg": {"diameter": f"{D * (1 - c)} mm"},
        "hole": {"diameter": f"{D} mm", "chamfer_width": f"{w} mm",
                 "chamfer_angle": f"{rng.uniform(25, 60)} deg", "depth": f"{rng.uniform(0.5, 3) * D} mm"},
        "contact": {"friction": mu},
        "errors": {"lateral": f"{lat} mm", "angular": f"{ang} deg"},
        "support": {"lateral_stiffness": {"min": "1 N/mm", "max": "100 N/mm"},
                    "angular_stiffness": {"min": "5000 N*mm/rad", "max": "1000000 N*mm/rad"},
                    "compliance_center": {"min": "0 mm", "max": "100 mm"}},
        "machine": {"max_insertion_force": "100 N"},
    }
    if not rich:
        return raw
    on = lambda: rng.uniform() < 0.3  # noqa: E731
    if on():
        raw["contact"]["friction"] = {"min": mu * rng.uniform(0.3, 1.0), "max": mu}
    if on():  # tolerance bands: the clearance varies by up to half of itself
        t = D * c * rng.uniform(0.05, 0.25)
        raw["peg"]["diameter"] = {"min": f"{D * (1 - c) - t} mm", "max": f"{D * (1 - c)} mm"}
        raw["hole"]["diameter"] = {"min": f"{D} mm", "max": f"{D + t} mm"}
    if on():
        raw["errors"]["lateral"] = {"min": f"{-lat * rng.uniform(0, 1)} mm", "max": f"{lat} mm"}
        raw["errors"]["angular"] = {"min": f"{-ang} deg", "max": f"{ang * rng.uniform(0, 1)} deg"}
    if on():
        raw["payload"] = {"mass": f"{rng.uniform(0.05, 1.0)} kg",
                          "com_distance": f"{rng.uniform(0, 60)} mm",
                          "orientation": f"{rng.uniform(0, 180)} deg"}
    if on():
        raw["objective"] = {"minimize": "peak_insertion_force"}
    if on():
        raw["machine"]["force_direction_error"] = f"{rng.uniform(0.5, 10)} deg"
    if on():
        raw["limits"] = {"max_contact_force": f"{rng.uniform(5, 100)} N"}
    if on():
        key, val = [("lateral_stiffness", f"{10 ** rng.uniform(0, 2)} N/mm"),
                    ("angular_stiffness", f"{10 ** rng.uniform(3.7, 6)} N*mm/rad"),
                    ("compliance_center", f"{rng.uniform(0, 100)} mm")][rng.integers(3)]
        raw["support"][key] = val
    return raw


def run(count: int, seed: int, out=print, rich: bool = False) -> dict:
    import numpy as np

    import rcc_opt.design.nlp as nlp_mod

    rng = np.random.default_rng(seed)
    real = nlp_mod.DesignNLP.solve
    solves: list = []

    def spy(self, start, radius=np.inf, **kw):
        solves.append(real(self, start, radius, **kw))
        return solves[-1]

    nlp_mod.DesignNLP.solve = spy
    rows = []
    try:
        for k in range(count):
            raw = random_spec(rng, k, rich)
            try:
                spec = parse_spec(raw)
            except SpecError as e:
                rows.append({"k": k, "status": "spec error", "message": e.located()})
                continue
            solves.clear()
            t = time.perf_counter()
            try:
                r = design(spec)
            except Exception as e:  # a crash is a defect: record it with the spec, go on
                rows.append({"k": k, "status": "crash", "message": f"{type(e).__name__}: {e}",
                             "raw": raw})
                continue
            row = {"k": k, "status": r.status, "message": r.message, "time_s": time.perf_counter() - t,
                   "unconverged": sum(not s.success for s in solves),
                   "fallbacks": sum(s.fallbacks for s in solves), "solves": len(solves)}
            if r.status == "optimal":
                row["exact"] = exact_record(r.problem, r.support, r.worst.scenario)
            rows.append(row)
    finally:
        nlp_mod.DesignNLP.solve = real
    counts = Counter(r["status"] for r in rows)
    out(f"{count} random specs (seed {seed}{', rich' if rich else ''}): " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    for r in rows:
        if r["status"] not in ("optimal", "infeasible"):
            out(f"  fuzz{r['k']}: {r['status']}: {r['message']}")
            if r["status"] == "crash":
                out(f"    spec: {r['raw']}")
    inf: dict = {}
    for r in rows:
        if r["status"] == "infeasible":
            inf.setdefault(r["message"].split(" (")[0].split(";")[0][:70], []).append(r["k"])
    for msg, ks in sorted(inf.items(), key=lambda kv: -len(kv[1])):
        out(f"  infeasible x{len(ks)}: {msg} ... (fuzz{', fuzz'.join(map(str, ks))})")
    designed = [r for r in rows if "solves" in r]
    out(f"IPOPT solves: {sum(r['solves'] for r in designed)}, of which unconverged "
        f"{sum(r['unconverged'] for r in designed)} (phase 1 solves get no second try); second "
        f"tries (exact Hessian, phase 2) {sum(r['fallbacks'] for r in designed)} in "
        f"{sum(r['fallbacks'] > 0 for r in designed)} designs")
    ex = [r["exact"] for r in rows if "exact" in r]
    if ex:
        same = sum(e["same_sequence"] for e in ex)
        pf = [e["peak_contact_force_rel"] for e in ex if e["peak_contact_force_rel"] is not None]
        pz = [e["peak_insertion_force_rel"] for e in ex if e["peak_insertion_force_rel"] is not None]
        out(f"exact geometry at the certified worst case: same sequence {same}/{len(ex)}; "
            f"peak contact force rel. diff. median {statistics.median(pf):.2e}, max {max(pf):.2e}; "
            f"peak insertion force median {statistics.median(pz):.2e}, max {max(pz):.2e}")
        warned = [r for r in rows if "exact" in r and r["exact"]["warning"]]
        out(f"exact-geometry warnings (design.json exact_check.warning): {len(warned)} of {len(ex)}"
            + (" (fuzz" + ", fuzz".join(str(r["k"]) for r in warned) + ")" if warned else ""))
        for r in rows:
            e = r.get("exact")
            if e and not e["same_sequence"]:
                out(f"  fuzz{r['k']}: sequences differ (closed / exact: {e['sequence']}; exact "
                    f"stopped at {e['stop_reason']}); peak contact force "
                    f"{e['peak_contact_force_closed_N']:.4g} / {e['peak_contact_force_exact_N']:.4g} N, "
                    f"peak insertion force {e['peak_insertion_force_closed_N']:.4g} / "
                    f"{e['peak_insertion_force_exact_N']:.4g} N")
    times = [r["time_s"] for r in designed if r["status"] != "infeasible"]
    if times:
        out(f"design time (non-infeasible): median {statistics.median(times):.3f} s, "
            f"max {max(times):.3f} s, total {sum(times):.1f} s")
        slow = sorted((r for r in designed if r["time_s"] > SLOW_S), key=lambda r: -r["time_s"])
        for r in slow:
            out(f"  slow: fuzz{r['k']} {r['time_s']:.2f} s ({r['status']}, {r['solves']} IPOPT solves)")
    return {"rows": rows, "counts": counts}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=60, help="random specs (default 60)")
    ap.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    ap.add_argument("--rich", action="store_true",
                    help="optional features too (bands, payload, objective, limits, fixed keys)")
    a = ap.parse_args(argv)
    t = time.perf_counter()
    res = run(a.count, a.seed, rich=a.rich)
    print(f"{time.perf_counter() - t:.1f} s in all")
    return 0 if not (res["counts"].get("failed", 0) or res["counts"].get("crash", 0)) else 1


if __name__ == "__main__":
    sys.exit(main())

"""Per problems/ design spec: the design, its objective, active constraints and solve time, and
the NLP iterations of the exchange loop run from the GP seed alone and from the bound midpoint
alone (the multi-start runs both and more).

    python benchmarks/starts.py
"""
import glob
import statistics
import time
from pathlib import Path

from rcc_opt.design.problem import build_problem
from rcc_opt.design.solve import _exchange, design, run_seed
from rcc_opt.design.screen import midpoint
from rcc_opt.design.worst import certify, violated
from rcc_opt.spec import load_spec

ROOT = Path(__file__).resolve().parents[1]


def single_start(problem, start):
    """Phase 1 (corner scenarios) then phase 2 (box search) from one start: (iterations, outer
    iterations, certified objective, feasible, seconds)."""
    log, corners = [], problem.corner_scenarios()
    t = time.perf_counter()
    x1, _, _, _, info = _exchange(problem, start, corners, log, None, max_outer=8)
    if x1 is None:
        return None
    it = info["iterations"]
    xn, _, _, _, info = _exchange(problem, x1, corners, log, 41)
    it += info["iterations"]
    c = certify(problem, xn, 41)
    return it, len(log), c.value, not violated(c.margins), time.perf_counter() - t


def main():
    for p in sorted(glob.glob(str(ROOT / "problems" / "design_*.toml"))):
        spec = load_spec(p)
        design(spec)  # one-off caches
        ts = []
        for _ in range(3):
            t = time.perf_counter()
            r = design(spec)
            ts.append(time.perf_counter() - t)
        name = Path(p).stem
        if r.status != "optimal":
            print(f"{name}: {r.status}: {r.message} ({statistics.median(ts):.3f} s)")
            continue
        act = [c["name"] for c in r.constraints if c["active"]]
        pb = build_problem(spec)
        seed = run_seed(spec, pb)
        s = single_start(pb, seed["support_internal"]) if seed.get("support_internal") else None
        m = single_start(pb, midpoint(pb))
        x = r.support
        fmt = "%d it, %d outer, %.5g N, feasible %s, %.3f s"
        print(f"{name}: K_x {x['Kx']:.4g} N/mm, K_theta {x['Kt']:.4g} N mm/rad, L_g {x['Lg']:.4g} mm; "
              f"objective {r.objective:.5g} N; active {', '.join(act)}; median {statistics.median(ts):.3f} s; "
              f"won by {r.solver['start']}; GP seed {seed.get('objective') or float('nan'):.5g} N "
              f"({seed.get('status')}); from the seed alone: {fmt % s if s else 'seed infeasible'}; "
              f"from the midpoint alone: {fmt % m if m else 'failed'}", flush=True)


if __name__ == "__main__":
    main()

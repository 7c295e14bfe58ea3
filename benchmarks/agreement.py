"""Closed forms against the exact-geometry solver: worst relative difference per quantity.

    python benchmarks/agreement.py

Runs the 49-case grid of tests/test_exact_vs_closed.py (every sign family, |eps0| <= cR, L_g
from 0.3 to 45 mm, mu 0.1 and 0.3, c = 0.0026 and 0.01) and prints, per quantity, the worst
relative difference and its case, then the worst peak-F_z case with eps0 and R - r scaled by
1, 1/2 and 1/4 (the difference should halve with each).
"""
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import test_exact_vs_closed as T  # noqa: E402
t = time.perf_counter()
rows = [(g, T.run(**g)) for g in T.GRID]
print(f"{len(rows)} cases in {time.perf_counter() - t:.1f} s; same sequence {sum(r['same_sequence'] for _, r in rows)}/{len(rows)}")
for k in ("l2_rel", "l2p_rel", "peak_Fz_rel", "peak_f_rel"):
    vals = [(r[k], g) for g, r in rows if r.get(k) is not None]
    v, g = max(vals, key=lambda x: x[0])
    print(f"{k}: worst {100 * v:.3f} % over {len(vals)} cases at {g}")
# scaling: the worst peak-Fz case scaled by 1, 1/2, 1/4
v, g = max(((r["peak_Fz_rel"], g) for g, r in rows), key=lambda x: x[0])
for s in (1.0, 0.5, 0.25):
    r = T.run(**g, scale=s)
    print(f"scale {s}: peak_Fz_rel {100 * r['peak_Fz_rel']:.3f} %, peak_f_rel {100 * r['peak_f_rel']:.3f} %")

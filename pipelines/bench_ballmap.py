"""Benchmark of the ball-map correspondence (not a test: it prints a table).

Two smooth random loops (a perturbed circle and a smaller, shifted one, crossing it) are
sampled with n points each; the two-way ball-map with its lacing (``ball_map``) is timed
against a reference computed in the same run on the same points: a KD-tree build and one
nearest-neighbour query each way (``cKDTree(Q).query(P)`` and ``cKDTree(P).query(Q)``).
The growth column is the time ratio to the previous row divided by the ratio of
``n log n``: about 1 means the cost grows like ``n log n``.  The verdict column times
``check_compatibility`` on the map already computed.

Usage::

    python pipelines/bench_ballmap.py [--sizes 1000 5000 10000 100000] [--repeat 3] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from slicerecon.morph.ballmap import ball_map
from slicerecon.morph.compatibility import check_compatibility  # noqa: E402


def loop(n, rng, base, centre):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rad = base + sum(rng.uniform(0, 0.03) * np.sin(k * t + rng.uniform(0, 2 * np.pi)) for k in (2, 3, 5))
    return np.column_stack([rad * np.cos(t), rad * np.sin(t)]) + centre


def best_of(fn, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 5000, 10000, 100000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    print(f"{'n':>8} {'ball_map s':>11} {'ref s':>9} {'ratio':>7} {'growth/nlogn':>13} "
          f"{'verdict s':>10} {'pairs':>8}  verdict")
    prev = None
    for n in args.sizes:
        rng = np.random.default_rng(args.seed)
        P = loop(n, rng, 1.0, (0.0, 0.0))
        Q = loop(n, rng, 0.85, (0.2, 0.05))
        ball_map(P[:100], Q[:100])  # warm up imports
        rep = args.repeat if n <= 20000 else 1
        t_bm = best_of(lambda: ball_map(P, Q), rep)
        t_ref = best_of(lambda: (cKDTree(Q).query(P), cKDTree(P).query(Q)), rep)
        bm = ball_map(P, Q)
        t_v = best_of(lambda: check_compatibility(None, ball=bm), rep)
        verdict = check_compatibility(None, ball=bm).summary()
        growth = ""
        if prev is not None:
            n0, t0 = prev
            growth = f"{(t_bm / t0) / ((n * np.log(n)) / (n0 * np.log(n0))):.2f}"
        print(f"{n:>8} {t_bm:>11.4f} {t_ref:>9.4f} {t_bm / t_ref:>7.1f} {growth:>13} {t_v:>10.4f} "
              f"{len(bm.p):>8}  {verdict}")
        prev = (n, t_bm)


if __name__ == "__main__":
    main()

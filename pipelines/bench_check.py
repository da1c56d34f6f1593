"""Benchmark of the mesh check that the repairing loft runs each round (not a test: it prints).

A seeded test mesh of about ``--faces`` triangles is made: two crossing tori of many thin
triangles (like the lofted slabs) with some faces flipped and some removed.  On it, in the
same run:

* the local invariants of :func:`slicerecon.mesh.checks.problem_faces` (``_defects``: the edge
  table, orientation, fans, degenerate and repeated faces) against a plain numpy reference,
  the edge count by ``np.unique`` over sorted rows (``return_inverse``, ``return_counts``);
* :func:`slicerecon.mesh.checks.self_intersecting_faces` (the mesh cut into boxes, one pymeshlab
  call per box) against one pymeshlab call on the whole mesh, and the two selections
  compared;
* the same with the test limited to ``candidates`` (the faces of one torus and the faces
  whose boxes meet it), as the loft's later rounds call it.

Usage::

    python pipelines/bench_check.py [--faces 1000000] [--repeat 2] [--seed 0]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
import sys

import numpy as np

try:
    import slicerecon  # noqa: F401
except ModuleNotFoundError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _bench import git_revision, machine_line  # noqa: E402

from slicerecon.mesh import geometry as M_mgeom
from slicerecon.mesh import checks as M_checks


def torus(R, r, nu, nv, centre):
    """A closed torus of ``2 nu nv`` outward triangles, long in the ``u`` direction when
    ``nu < nv`` (thin triangles, as a slab between two slices)."""
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, nu, endpoint=False),
                       np.linspace(0, 2 * np.pi, nv, endpoint=False), indexing="ij")
    V = np.column_stack([((R + r * np.cos(v)) * np.cos(u)).ravel(),
                         ((R + r * np.cos(v)) * np.sin(u)).ravel(), (r * np.sin(v)).ravel()])
    V = V + centre
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    F = np.concatenate([np.column_stack([a.ravel(), b.ravel(), c.ravel()]),
                        np.column_stack([a.ravel(), c.ravel(), d.ravel()])])
    return V, F


def test_mesh(faces: int, seed: int):
    rng = np.random.default_rng(seed)
    nv = int(np.sqrt(faces / 2 / 2 / 4))  # two tori, nu = 4 nv
    A = torus(10.0, 3.0, 4 * nv, nv, (0.0, 0.0, 0.0))
    B = torus(10.0, 3.0, 4 * nv, nv, (5.0, 0.0, 1.0))
    V = np.vstack([A[0], B[0]])
    F = np.vstack([A[1], B[1] + len(A[0])])
    owner = np.repeat([0, 1], [len(A[1]), len(B[1])])
    flip = rng.random(len(F)) < 1e-4
    F[flip] = F[flip][:, ::-1]
    keep = rng.random(len(F)) > 1e-4
    return V, F[keep], owner[keep]


def best_of(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--faces", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    git_revision()  # the code that runs, before this run writes anything
    V, F, owner = test_mesh(args.faces, args.seed)
    V, F = M_mgeom.as_mesh(V, F)
    print(f"slicerecon {git_revision()}; {machine_line()}; seed {args.seed}; "
          f"{len(F)} faces, {len(V)} vertices; best of {args.repeat}")

    def reference_edges():
        he = np.stack([F, np.roll(F, -1, axis=1)], axis=-1).reshape(-1, 2)
        return np.unique(np.sort(he, axis=1), axis=0, return_inverse=True, return_counts=True)

    t_ref, ref = best_of(reference_edges, args.repeat)
    t_def, d = best_of(lambda: M_checks._defects(V, F), args.repeat)
    assert np.array_equal(d.count, ref[2])
    print(f"local invariants (_defects): {t_def:8.3f} s   np.unique edge count over rows: "
          f"{t_ref:8.3f} s   ratio {t_def / t_ref:5.2f}")

    def one_call(faces):
        used, sub = np.unique(faces, return_inverse=True)
        return M_checks._self_intersecting(V[used], sub.reshape(-1, 3))

    t_one, whole = best_of(lambda: one_call(F), args.repeat)
    t_box, boxes = best_of(lambda: M_checks.self_intersecting_faces(V, F), args.repeat)
    print(f"self-intersections, boxes:   {t_box:8.3f} s   one pymeshlab call:            "
          f"{t_one:8.3f} s   ratio {t_box / t_one:5.2f}   same faces: "
          f"{np.array_equal(boxes, whole)} ({len(whole)})")

    # candidates: the second torus and every face whose box meets its box
    corners = V[F]
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    mine = owner == 1
    a, b = lo[mine].min(axis=0), hi[mine].max(axis=0)
    cand = mine | np.all((hi >= a) & (lo <= b), axis=1)
    idx = np.flatnonzero(cand)
    t_one_c, whole_c = best_of(lambda: one_call(F[idx]), args.repeat)
    t_box_c, boxes_c = best_of(lambda: M_checks._self_intersecting_in_boxes(V, F[idx]), args.repeat)
    print(f"  on {len(idx)} candidates:    {t_box_c:8.3f} s   one pymeshlab call:            "
          f"{t_one_c:8.3f} s   ratio {t_box_c / t_one_c:5.2f}   same faces: "
          f"{np.array_equal(boxes_c, whole_c)} ({len(whole_c)})")
    t_pf, bad = best_of(lambda: M_checks.problem_faces(V, F), args.repeat)
    print(f"problem_faces (whole):       {t_pf:8.3f} s   {int(bad.sum())} faces flagged")


if __name__ == "__main__":
    main()

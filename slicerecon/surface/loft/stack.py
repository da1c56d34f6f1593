"""The loft's entry point: :func:`loft_stack`, one closed surface through every contour of a
stack, lofted in rounds (:mod:`.rounds`) with a pool of workers where it pays."""

from __future__ import annotations

from .pool import _piece_pool
from .rounds import _loft_rounds

__all__ = ["loft_stack"]


def loft_stack(stack, *, method: str = "circular", frames: int | None = None,
               cap: str = "smooth", cap_height: float | None = None, progress: bool = False,
               fine_grids: bool = False, repair: bool = True, max_rounds: int = 5,
               relace: bool = True, workers: int = 1, as_written=None):
    """Loft one closed surface through every contour of a stack.

    Parameters
    ----------
    stack : StackContours
        Contours of one label (frame mm, outer loops CCW, holes CW).
    method : str
        Trajectory path of the b-morph slabs: ``"circular"`` (default), ``"linear"`` or
        ``"parabolic"``; or a baseline morph (``"li"``, ``"cp"``, ``"ci"``, ``"lb"``,
        ``"hp"``) that sweeps every ``1-1`` slab instead.
    frames : int, optional
        Number of in-between steps per slab (rows of vertices per slab is ``frames - 1``).
        By default each b-morph slab takes rows half a sample spacing ``h`` apart along its
        trajectories (``round(2 sqrt(dz^2 + L^2) / h)`` for their mean in-plane length
        ``L``, between ``round(2 dz / h)`` and four times that) and every other piece
        ``max(2, round(2 dz / h))``.  A slab's rows hold one vertex per sample of one of
        its contours, so its triangles are about twice as wide as they are tall (rows a
        whole sample apart bent the slices past the crease target).
    cap : {"smooth", "flat", "none"}
        How regions close where an object or a hole starts or ends.
    cap_height : float, optional
        Height of every cap in mm; by default each cap's own, from the data: within one
        slice spacing, where the trend of the region's area over its last slices closes it
        (:func:`.caps.cap_height`).
    progress : bool
        Show a progress bar over the slice gaps.
    fine_grids : bool
        Mesh the level-set pieces (shape-based slabs, eroded caps) on the finest grid
        first rather than on the sample spacing first: more faces, and a second chance
        where the coarse pieces meet their neighbours badly.
    repair : bool
        Check the surface (:func:`slicerecon.mesh.checks.problem_faces`: open, non-manifold,
        misoriented, degenerate or self-intersecting faces) and re-make each piece that
        holds a problem another way, then check again, for up to ``max_rounds`` rounds: a
        circular or parabolic b-morph slab is made straight (the linear b-morph of the same
        lacing), then shape-based; a baseline slab goes shape-based; a shape-based slab
        takes its first and last levels near the contours, then moves one rung down its
        grid ladder; a smooth cap becomes eroded, then moves one rung down its grid ladder,
        then becomes flat; a piece at the end of its ladder hands its slice gap to one
        shape-based slab of every loop on both slices.
        ``summary.repairs`` counts what was changed and ``summary.problems`` lists what is
        left (empty when the surface passes).
    max_rounds : int
        Rounds of checking with ``repair`` (each re-lofts the stack and re-checks it).
    relace : bool
        A ``1-1`` pair that fails the b-compatibility check only on short stretches (at
        most a quarter of either contour) is still b-morphed: the stretches are re-laced
        in order along both contours and their pairs travel straight
        (:func:`slicerecon.morph.relace.repair_lacing`; treatment ``b-morph re-laced
        locally``).  ``False`` lofts every such pair shape-based.
    workers : int
        Worker processes for the pieces that need no other piece (the ball-maps of the
        ``1-1`` pairs, the shape-based pieces, the level-set speeds, the caps' medial
        targets) and for the self-intersection test of the check.  Used on a stack of at
        least ``_POOL_MIN_VERTICES`` contour vertices (below that, starting the processes
        costs more than they save); the surface is the same, bit for bit, whatever the count.
    as_written : callable, optional
        ``(n, 3)`` frame mm -> ``(n, 3)`` float64: the vertices as the output file will hold
        them (:class:`.float32.PhysicalFloat32`: in the input's physical frame, rounded to
        float32 as PLY and STL hold them), where the check tests the surface again after it
        passes in the frame; default the frame's vertices rounded to float32.

    Returns
    -------
    V : (n, 3) float
        Frame mm.
    F : (m, 3) int
        Outward faces.
    summary : LoftSummary
    """
    pool = _piece_pool(stack, workers)
    try:
        out = _loft_rounds(stack, method=method, frames=frames, cap=cap,
                           cap_height=cap_height, progress=progress, fine_grids=fine_grids,
                           repair=repair, max_rounds=max_rounds, relace=relace, pool=pool,
                           as_written=as_written)
    except BaseException:
        if pool is not None:  # an error or Ctrl-C: the workers stop now
            from ...workers import stop

            stop(pool)
        raise
    if pool is not None:
        pool.shutdown()
    return out

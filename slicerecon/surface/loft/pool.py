"""The loft's worker processes: the pool for the pieces that need no other piece (started
only on a stack large enough to gain from it), what each worker imports as it starts, and
the warning when the pool breaks and the loft goes on in this process."""

from __future__ import annotations

__all__ = ["WorkersWarning"]


#: A stack of fewer contour vertices is lofted in this process whatever ``workers`` says:
#: starting the worker processes (each imports numpy, scipy, scikit-image and libigl,
#: about two seconds) costs more than they save below it.  With two workers on the frog:
#: the blood (22 000 vertices) 8.2 s in one process against 9.0 s, twice each; the stomach
#: (27 000) and the stomach upsampled 2x in-plane (48 000) no faster either way; the
#: skeleton (116 000) 40 s against 32 s.
_POOL_MIN_VERTICES = 50000


def _piece_pool(stack, workers: int):
    """A pool of ``workers`` spawned processes for the stack's independent pieces, or None
    (one worker, or a stack too small to gain from more)."""
    if int(workers) <= 1:
        return None
    n = sum(len(c.points) for s in stack.slices for c in s)
    if n < _POOL_MIN_VERTICES:
        return None
    from ...workers import spawn_pool

    return spawn_pool(int(workers), initializer=_warm_worker)


class WorkersWarning(UserWarning):
    """The worker processes of a loft could not start or died; it goes on in this process."""


def _pool_broke(exc):
    """Warn that the pool broke (returns None, the pool the loft goes on with)."""
    import warnings

    warnings.warn("the loft's worker processes failed (" + " ".join(str(exc).split())
                  + "); a script that passes workers > 1 must run its code under "
                  "'if __name__ == \"__main__\":'; lofting in this process instead",
                  WorkersWarning, stacklevel=3)
    return None


def _warm_worker() -> None:
    """Import in each worker, as it starts, what its first piece would wait for; leave
    Ctrl-C to the main process (which stops the workers)."""
    import igl.copyleft.cgal  # noqa: F401  (the self-intersection test)
    import skimage.measure  # noqa: F401

    from ...mesh import checks  # noqa: F401
    from ...morph import compatibility, relace  # noqa: F401  (and the ball-map with them)
    from ...workers import ignore_interrupts

    ignore_interrupts()

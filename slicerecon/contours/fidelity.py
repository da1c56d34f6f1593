"""Contours true to the pixels: a slice's smoothed contours classify its pixel centres as its
mask does, every centre of the region inside and every other outside.

The marching-squares loops of a mask have one vertex on each pixel edge whose two centres
differ, at its midpoint, and one segment per pixel cell, between two of its edges.  A
vertex may move anywhere along its own edge short of the two centres and the loop still
classifies every centre as the mask does: each segment stays in its cell and cuts off the
same corners, and the two segments of a saddle cell, cutting opposite corners, cannot cross
(the 2D analogue of surface nets, whose vertices stay in their cells).  So the loops stay
embedded and true to the pixels however their vertices slide.

:func:`pixel_true` keeps the smoothing (:mod:`.smoothing`) where it is true to the pixels,
and where it puts a centre on the wrong side (it cuts pixel corners and one-pixel spurs)
splices in, near that centre, those edge-bound vertices (:func:`constrained`: each where the
smoothed curve crosses its edge, ``PIXEL_TRUE_MARGIN_PX`` off the centres, relaxed along
its edge), round after round until no centre is wrong; the last round gives a loop still
wrong all of them, true by construction.  The smoothed curve itself stays beside the
contour as its guide (:attr:`slicerecon.contours.slices.Contour.smooth`).
"""

from __future__ import annotations

import numpy as np

from .curves import cumulative_length, loop_at

#: A constrained vertex stays this far (pixels) from either centre of its edge: in the
#: middle half of the edge.  Where the smoothed curve cuts a pixel's corner off, the two
#: vertices on the edges of that corner both stop here, and the edge between them is
#: ``0.25 sqrt 2 = 0.35`` px long: no sliver.  The curve then passes the centre at 0.18 px
#: at least, ten times more than the resampling chords stray from a round loop
#: (``SAMPLE_CHORD_PX`` = 0.02 px, :func:`slicerecon.contours.slices._loop_spacings`).
PIXEL_TRUE_MARGIN_PX = 0.25

#: Rounds of the constrained Taubin relaxation of the vertices slid along their edges
#: (:func:`constrained`), and its two steps (Taubin's lambda and mu: 1 / lambda + 1 / mu =
#: 0.11, the pass band of the usual choice, so that the long waves of the curve stay).
PIXEL_TRUE_RELAX = 10
TAUBIN_STEPS = (0.5, -0.53)

#: Rounds that splice the constrained vertices near each wrong centre into the smoothed
#: loop, the last giving a loop still wrong all of them.
PIXEL_TRUE_ROUNDS = 3


def rasterised(loops_px: list[np.ndarray], shape: tuple[int, int]) -> np.ndarray:
    """``(rows, cols)`` bool: the pixel centres inside the loops (pixel ``(x, y)``), by the
    even-odd rule, so that holes and islands count as the mask's nesting does.

    One scanline pass over every segment of every loop: each crossing of a segment with a
    row of centres (half-open in y, ``min(y0, y1) <= y < max(y0, y1)``) toggles every centre
    right of it, a histogram of the crossings summed along the rows.
    """
    rows_n, cols_n = shape
    loops_px = [np.asarray(lp, dtype=float) for lp in loops_px if len(lp)]
    if not loops_px:
        return np.zeros(shape, dtype=bool)
    p = np.concatenate(loops_px)
    q = np.concatenate([np.roll(lp, -1, axis=0) for lp in loops_px])
    lo, hi = np.minimum(p[:, 1], q[:, 1]), np.maximum(p[:, 1], q[:, 1])
    first = np.ceil(lo).astype(np.int64)
    count = np.maximum(np.ceil(hi).astype(np.int64) - first, 0)
    seg = np.repeat(np.arange(len(p)), count)
    row = first[seg] + np.arange(len(seg)) - np.repeat(np.cumsum(count) - count, count)
    t = (row - p[seg, 1]) / (q[seg, 1] - p[seg, 1])
    x = p[seg, 0] + t * (q[seg, 0] - p[seg, 0])
    keep = (row >= 0) & (row < rows_n)
    col = np.clip(np.floor(x[keep]).astype(np.int64) + 1, 0, cols_n)
    hist = np.bincount(row[keep] * (cols_n + 1) + col, minlength=rows_n * (cols_n + 1))
    return (np.cumsum(hist.reshape(rows_n, cols_n + 1), axis=1)[:, :cols_n] & 1).astype(bool)


def constrained(raw: list[np.ndarray], smooth: list[np.ndarray]) -> list[np.ndarray]:
    """Each marching-squares loop ``raw`` (pixel ``(x, y)``, vertices at pixel-edge
    midpoints) with its vertices slid along their edges to where the smoothed loop
    (``smooth``, its uniform samples as :class:`.smoothing._Lowpass` makes them, the first
    at the raw loop's first vertex) crosses them, ``PIXEL_TRUE_MARGIN_PX`` short of the
    centres at most, then relaxed (all loops of the slice at once)."""
    if not raw:
        return []
    sizes = np.array([len(r) for r in raw])
    start = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    idx = np.arange(sizes.sum())
    owner = np.repeat(np.arange(len(raw)), sizes)
    nxt = np.where(idx + 1 == start[owner] + sizes[owner], start[owner], idx + 1)
    prv = np.where(idx == start[owner], start[owner] + sizes[owner] - 1, idx - 1)
    r = np.concatenate(raw)
    P, T = map(np.concatenate, zip(*[_curve_at_vertices(a, b) for a, b in zip(raw, smooth)]))
    # the edge of each vertex: along x where x is at a half pixel, else along y
    along_x = np.abs(r[:, 0] - np.round(r[:, 0])) > 0.25
    e = np.where(along_x[:, None], [1.0, 0.0], [0.0, 1.0])
    # the smoothed curve near the vertex as the line P + sigma T; it crosses v + tau e at
    # tau = cross(P - v, T) / cross(e, T); an edge along the curve: its nearest point
    d = P - r
    den = e[:, 0] * T[:, 1] - e[:, 1] * T[:, 0]
    num = d[:, 0] * T[:, 1] - d[:, 1] * T[:, 0]
    tau = np.where(np.abs(den) > 1e-6 * np.linalg.norm(T, axis=1),
                   num / np.where(den == 0.0, 1.0, den), np.sum(d * e, axis=1))
    lim = 0.5 - PIXEL_TRUE_MARGIN_PX
    tau = np.clip(tau, -lim, lim)
    # where the smoothed curve is far off the band (a spur a pixel or two wide), the
    # vertices stop at alternate ends of their edges, a zigzag: relaxed away by Taubin
    # steps (a Laplacian step, then a slightly larger one back, so that the loop does not
    # shrink), each vertex along its own edge and inside its band
    for _ in range(PIXEL_TRUE_RELAX):
        for step in TAUBIN_STEPS:
            v = r + tau[:, None] * e
            mid = 0.5 * (v[prv] + v[nxt])
            tau = np.clip(tau + step * np.sum((mid - v) * e, axis=1), -lim, lim)
    return np.split(r + tau[:, None] * e, start[1:])


def _curve_at_vertices(raw: np.ndarray, smooth: np.ndarray):
    """``(P, T)``: the smoothed loop at the raw loop's vertices (by raw arc length, where
    its uniform samples came from) and its chord across one sample step there."""
    s = cumulative_length(raw, closed=True)
    ds = s[-1] / len(smooth)
    return (_at_places(smooth, s[-1], s[:-1]),
            _at_places(smooth, s[-1], (s[:-1] + ds) % s[-1])
            - _at_places(smooth, s[-1], (s[:-1] - ds) % s[-1]))


def true_to_pixels(raw: list[np.ndarray], smooth: list[np.ndarray], shape, *, frame,
                   spacings, untangle):
    """The final loops of a slice, true to its pixels, and their twins (:func:`pixel_true`).

    ``raw``, ``smooth``: the marching-squares loops and their smoothing's samples (pixels);
    ``shape`` the slice's; ``frame`` ``(dx, dy, x0, y0)`` mm; ``spacings`` each loop's
    sample spacing (mm) or None; ``untangle(loops_mm, fallback_mm)`` the loops with each
    that touches or crosses itself or another falling back (a loop that falls back is its
    own twin).
    """
    scale, origin = np.array(frame[:2], dtype=float), np.array(frame[2:], dtype=float)
    held = constrained(raw, smooth)
    held_mm = [lp * scale + origin for lp in held]
    fell = set()

    def finish(loops_px):
        first = [lp * scale + origin for lp in loops_px]
        final = untangle(first, held_mm)
        fell.clear()
        fell.update(i for i, (f, a) in enumerate(zip(final, first)) if f is not a)
        return final

    final, twins = pixel_true(raw, smooth, held, rasterised(raw, shape), spacings=spacings,
                              scale=scale, finish=finish,
                              to_px=lambda lp: (lp - origin) / scale,
                              to_mm=lambda lp: lp * scale + origin)
    return final, [None if i in fell else t for i, t in enumerate(twins)]


def pixel_true(raw: list[np.ndarray], dense: list[np.ndarray], held: list[np.ndarray],
               truth: np.ndarray, *, spacings, scale, finish, to_px, to_mm):
    """The final loops of a slice: the smoothed loops, resampled, with the constrained
    vertices spliced in wherever the smoothing puts a pixel centre on the wrong side.

    Everything is placed by arc length along the raw loop: the smoothing's samples are
    uniform in it and each constrained vertex is its raw vertex slid along its edge, so the
    two splice by that one parameter.

    Parameters
    ----------
    raw : list of (n, 2) float ndarray
        The marching-squares loops (pixels).
    dense : list of (m, 2) float ndarray
        Their smoothing's samples (:func:`.smoothing._lowpass`), at uniform raw arc lengths.
    held : list of (n, 2) float ndarray
        The raw loops constrained to their edges (:func:`constrained`): true to the pixels.
    truth : (rows, cols) bool ndarray
        The pixel centres inside the raw loops (:func:`rasterised`).
    spacings : (L,) float ndarray or None
        Each loop's sample spacing (mm), or None not to resample (then the smoothing's
        samples are the loop's points).
    scale : (2,) float
        ``(dx, dy)``: mm per pixel.
    finish : callable
        ``finish(loops_px)``: pixel loops to the final mm loops (to mm, untangled).
    to_px, to_mm : callable
        A final mm loop back to pixel ``(x, y)``, and a pixel loop to mm.

    Returns
    -------
    loops : list of (n, 2) float ndarray
        The final loops (mm).
    twins : list of None or (guide, at)
        Per loop, None where nothing was spliced in, else its smoothed twin: the smoothed
        loop resampled as if nothing were (``(m, 2)`` mm; the b-morph's correspondence is
        found on it), and where along it each point of the loop lies (``(n,)`` mm of its
        arc length).
    """
    from scipy.spatial import cKDTree

    scale = np.asarray(scale, dtype=float)
    arc = [cumulative_length(r, closed=True) for r in raw]
    places = [_smooth_places(d, a[-1], scale, sp)
              for d, a, sp in zip(dense, arc, [None] * len(raw) if spacings is None
                                  else spacings)]
    sizes = [len(r) for r in raw]
    first = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    tree = cKDTree(np.concatenate(held))
    chord = 0.5 if spacings is None else float(np.max(spacings, initial=0.0) / scale.min())
    # a centre a chord crosses lies within half the chord of its nearer end
    radius = 0.5 * chord + 1.0
    flagged = np.zeros(len(tree.data), dtype=bool)
    plain = [_at_places(d, a[-1], p) for d, a, p in zip(dense, arc, places)]
    for rnd in range(PIXEL_TRUE_ROUNDS + 1):
        flags = np.split(flagged, first[1:])
        made = [(pl, None) if not f.any() else _spliced(d, a, p, h, f, 0.5 * chord)
                for pl, d, a, p, h, f in zip(plain, dense, arc, places, held, flags)]
        loops = finish([m[0] for m in made])
        wrong = _misclassified([to_px(lp) for lp in loops], truth)
        if not len(wrong):
            break
        near = np.concatenate(tree.query_ball_point(wrong, r=radius)).astype(np.intp)
        if rnd == PIXEL_TRUE_ROUNDS - 1:  # the last round: the loops still wrong, whole
            owner = np.repeat(np.arange(len(raw)), sizes)
            near = np.flatnonzero(np.isin(owner, owner[near]))
        flagged[near] = True
    twins = []
    for (_, s_pts), pl, a, p in zip(made, plain, arc, places):
        if s_pts is None:
            twins.append(None)
            continue
        guide = to_mm(pl)
        cum = cumulative_length(guide, closed=True)
        twins.append((guide, np.interp(s_pts, np.append(p, a[-1]), cum)))
    return loops, twins


def _at_places(dense: np.ndarray, perimeter: float, places: np.ndarray) -> np.ndarray:
    """The smoothed loop (its uniform samples ``dense``, pixels) at raw arc lengths
    ``places``, along the chords between its samples."""
    return loop_at(dense, perimeter * np.arange(len(dense) + 1) / len(dense), places)


def _smooth_places(dense: np.ndarray, perimeter: float, scale: np.ndarray,
                   spacing: float | None) -> np.ndarray:
    """Raw arc lengths of a loop's final points: uniform in the smoothed loop's own arc
    length (its samples ``dense``) at ``spacing`` mm (as
    :func:`slicerecon.contours.curves.resample` places them), or every smoothed sample when
    ``spacing`` is None."""
    n = len(dense)
    if spacing is None:
        return perimeter * np.arange(n) / n
    s = cumulative_length(dense * scale, closed=True)
    k = max(3, int(round(s[-1] / spacing)))
    return np.interp(s[-1] * np.arange(k) / k, s, perimeter * np.arange(n + 1) / n)


def _spliced(dense, arc, places, held, flags, gap):
    """One loop's final points (pixels) and their raw arc lengths: the smoothed loop (its
    samples ``dense``) at the raw arc lengths ``places``, but the constrained vertices
    ``held[flags]`` at their own (``arc``), with the places within ``gap`` pixels (of arc,
    or of distance to a constrained neighbour: no sliver edge) of one left out."""
    perimeter = arc[-1]
    t = np.asarray(places, dtype=float)
    at = arc[:-1][flags]
    d = np.abs(t[:, None] - at[None, :])
    t = t[np.minimum(d, perimeter - d).min(axis=1) >= gap]
    s = np.concatenate([t, at])
    order = np.argsort(s, kind="stable")
    s, is_held = s[order], order >= len(t)
    pts = np.vstack([_at_places(dense, perimeter, t), held[flags]])[order]
    d_next = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    d_prev = np.roll(d_next, 1)
    short = ~is_held & (((d_next < gap) & np.roll(is_held, -1))
                        | ((d_prev < gap) & np.roll(is_held, 1)))
    return pts[~short], s[~short]


def _misclassified(loops_px: list[np.ndarray], truth: np.ndarray) -> np.ndarray:
    """``(m, 2)`` pixel ``(x, y)`` of the centres the loops put on the other side of
    ``truth``."""
    rows, cols = np.nonzero(rasterised(loops_px, truth.shape) != truth)
    return np.column_stack([cols, rows]).astype(float)

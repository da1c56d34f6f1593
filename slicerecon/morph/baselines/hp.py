"""HP, heat propagation (paper, section 2): the steady heat of the gap between the curves
(0 on P, 1 on Q), solved on a grid by Shortley-Weller differences, and its level sets as the
frames, the trajectories following its gradient.
"""

from __future__ import annotations

import numpy as np

from ...contours.curves import (
    closest_points,
    curve_length,
    point_in_polygon,
)
from ...errors import CompatibilityError
from ...tolerances import (
    ABS_ZERO,
    HP_MIN_LINK,
    OVERLAP_REL,
    ROUND_OFF_REL,
)
from ..base import (
    Morph,
)
from .common import (
    TIME_SAMPLES,
    _frames_morph,
    _inputs,
    _join,
    _resampled_pieces,
    _spacing,
    split_at_crossings,
)

__all__ = ['heat_field', 'heat_propagation', 'HP_GRID_DIVISIONS']


#: Heat Propagation grid spacing: the mean length of the two curves over this.
HP_GRID_DIVISIONS = 400
#: Heat Propagation: RK4 sub-steps per level step ``1 / (TIME_SAMPLES - 1)``.
HP_SUBSTEPS = 4


def _axis_hits(x0, y0, sign, axis, h, A, B):
    """Parameter in (0, 1] of the first crossing of the axis-aligned links from ``(x0, y0)``
    (length ``h`` along ``axis``, direction ``sign``) with the segments ``A -> B``; ``inf`` if
    none.  Returns ``(theta, which)`` with ``which`` the index of the segment hit."""
    L = len(x0)
    theta = np.full(L, np.inf)
    which = np.full(L, -1)
    along, across = (0, 1) if axis == 0 else (1, 0)
    o_al = x0 if axis == 0 else y0
    o_ac = y0 if axis == 0 else x0
    a_ac, b_ac = A[:, across], B[:, across]
    a_al, b_al = A[:, along], B[:, along]
    den = b_ac - a_ac
    for s in range(0, L, 1024):
        oc = o_ac[s:s + 1024, None]
        oa = o_al[s:s + 1024, None]
        straddle = ((a_ac - oc) * (b_ac - oc) <= 0) & (den != 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(straddle, (oc - a_ac) / np.where(den != 0, den, 1.0), np.nan)
            cross = a_al + f * (b_al - a_al)
            th = (cross - oa) * sign[s:s + 1024, None] / h
        ok = straddle & (th >= -ROUND_OFF_REL) & (th <= 1 + ROUND_OFF_REL)
        th = np.where(ok, th, np.inf)
        j = np.argmin(th, axis=1)
        r = np.arange(len(j))
        theta[s:s + 1024] = th[r, j]
        which[s:s + 1024] = j
    return theta, which


def heat_field(boundaries, values, inside, *, spacing: float):
    """Steady heat (Laplace's equation) in a planar region, by Shortley-Weller differences.

    Parameters
    ----------
    boundaries : list of (n_j, 2) float
        Polylines (strokes; repeat a loop's first point at its end) bounding the region.
    values : list of float
        The temperature on each polyline (Dirichlet).
    inside : callable
        ``inside(points (k, 2)) -> (k,) bool``, the region.
    spacing : float
        Grid spacing.

    Returns
    -------
    xs, ys : (nx,), (ny,) float
        Grid node coordinates.
    u : (ny, nx) float
        The temperature at the nodes in the region, NaN elsewhere.
    grad : (ny, nx, 2) float
        Its gradient ``(du/dx, du/dy)`` at the nodes in the region (second-order one-sided
        at the boundary), elsewhere the value of the nearest node in the region.

    Notes
    -----
    At a node next to the boundary, each grid link that leaves the region is cut where it
    crosses a boundary polyline (at a fraction ``theta`` of the spacing, at least
    ``HP_MIN_LINK``) and the boundary value is used there: the five-point Laplacian on the
    uneven stencil (Shortley and Weller 1938), second-order accurate in the temperature.
    """
    h = float(spacing)
    xs, ys, ins = _heat_grid(boundaries, inside, h)
    jj, ii = np.nonzero(ins)
    if len(jj) == 0:
        raise CompatibilityError("hp: the gap between the curves holds no grid node")
    theta, nb, bval = _links(boundaries, values, xs, ys, ins, jj, ii, h)
    hh = theta * h
    sol = _solve_shortley_weller(hh, nb, bval)
    u = np.full(ins.shape, np.nan)
    u[jj, ii] = sol
    return xs, ys, u, _nearest_filled(ins, jj, ii, _gradient(sol, hh, nb, bval))


#: The four grid links of a node: (dj, di, axis, sign); +x, -x, +y, -y.
_LINKS = ((0, 1, 0, 1.0), (0, -1, 0, -1.0), (1, 0, 1, 1.0), (-1, 0, 1, -1.0))


def _heat_grid(boundaries, inside, h):
    """The grid over the boundaries (2.5 spacings beyond them) and its nodes in the region.

    Parameters
    ----------
    boundaries : list of (n_j, 2) float
    inside : callable
        The region's test.
    h : float
        Spacing.

    Returns
    -------
    xs, ys : (nx,), (ny,) float
        Node coordinates.
    ins : (ny, nx) bool
        Nodes in the region (never on the grid's border).
    """
    allpts = np.vstack(boundaries)
    lo = allpts.min(axis=0) - 2.5 * h
    hi = allpts.max(axis=0) + 2.5 * h
    xs = lo[0] + h * np.arange(int(np.ceil((hi[0] - lo[0]) / h)) + 1)
    ys = lo[1] + h * np.arange(int(np.ceil((hi[1] - lo[1]) / h)) + 1)
    X, Y = np.meshgrid(xs, ys)
    ins = inside(np.column_stack([X.ravel(), Y.ravel()])).reshape(X.shape)
    ins[[0, -1], :] = False
    ins[:, [0, -1]] = False
    return xs, ys, ins


def _links(boundaries, values, xs, ys, ins, jj, ii, h):
    """Each region node's four links: their length and the value at their far end.

    Parameters
    ----------
    boundaries : list of (n_j, 2) float
    values : list of float
    xs, ys : (nx,), (ny,) float
        Node coordinates.
    ins : (ny, nx) bool
        Nodes in the region.
    jj, ii : (N,) int
        Their rows and columns.
    h : float
        Spacing.

    Returns
    -------
    theta : (4, N) float
        Link length over ``h`` (in the order of ``_LINKS``): 1 to a node in the region, the
        fraction at which the link crosses a boundary (at least ``HP_MIN_LINK``) otherwise.
    nb : (4, N) int
        The unknown at the far end, or -1 where it is a boundary.
    bval : (4, N) float
        The boundary value there.
    """
    A = np.vstack([b[:-1] for b in boundaries])
    B = np.vstack([b[1:] for b in boundaries])
    val = np.concatenate([np.full(len(b) - 1, float(v)) for b, v in zip(boundaries, values)])
    N = len(jj)
    idx = np.full(ins.shape, -1)
    idx[jj, ii] = np.arange(N)
    theta = np.ones((4, N))
    nb = np.full((4, N), -1)
    bval = np.zeros((4, N))
    for d, (dj, di, axis, sg) in enumerate(_LINKS):
        inner = ins[jj + dj, ii + di]
        nb[d, inner] = idx[jj[inner] + dj, ii[inner] + di]
        out = np.flatnonzero(~inner)
        if out.size:
            x0, y0 = xs[ii[out]], ys[jj[out]]
            th, wh = _boundary_hits(x0, y0, axis, sg, h, A, B)
            theta[d, out] = np.clip(th, HP_MIN_LINK, 1.0)
            bval[d, out] = val[wh]
    return theta, nb, bval


def _boundary_hits(x0, y0, axis, sg, h, A, B):
    """Where links leaving the region from ``(x0, y0)`` cross the boundary segments.

    Parameters
    ----------
    x0, y0 : (L,) float
        The nodes.
    axis : int
        0 for links along x, 1 along y.
    sg : float
        Their direction, +1 or -1.
    h : float
        Their length.
    A, B : (s, 2) float
        The boundary segments.

    Returns
    -------
    theta : (L,) float
        :func:`_axis_hits`; 1 where the link crosses no segment (the polygon test and the
        crossing test disagree, a grazing link).
    which : (L,) int
        The segment hit, for a grazing link the segment nearest the link's midpoint.
    """
    th, wh = _axis_hits(x0, y0, np.full(len(x0), sg), axis, h, A, B)
    miss = ~np.isfinite(th)
    if miss.any():  # the polygon test and the crossing test disagree (grazing): nearest
        mid = np.column_stack([x0, y0])[miss]
        mid[:, axis] += 0.5 * sg * h
        _, _, seg, _ = closest_points(mid, np.vstack([A, B[-1:]]), closed=False)
        wh[miss] = np.clip(seg, 0, len(A) - 1)
        th[miss] = 1.0
    return th, wh


def _solve_shortley_weller(hh, nb, bval):
    """Solve the five-point Laplacian on the uneven stencil.

    Parameters
    ----------
    hh : (4, N) float
        Link lengths, in the order of ``_LINKS``.
    nb : (4, N) int
        Unknown at each link's far end, or -1.
    bval : (4, N) float
        Boundary value there.

    Returns
    -------
    (N,) float
        The temperature at the nodes.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.linalg import spsolve

    N = hh.shape[1]
    rows, cols, data = [np.arange(N)], [np.arange(N)], []
    diag = np.zeros(N)
    rhs = np.zeros(N)
    for (dp, dm) in ((0, 1), (2, 3)):
        hp_, hm = hh[dp], hh[dm]
        cp_ = 2.0 / (hp_ * (hp_ + hm))
        cm = 2.0 / (hm * (hp_ + hm))
        diag -= cp_ + cm
        for d, c in ((dp, cp_), (dm, cm)):
            inner = nb[d] >= 0
            rows.append(np.flatnonzero(inner))
            cols.append(nb[d][inner])
            data.append(c[inner])
            rhs[~inner] -= c[~inner] * bval[d][~inner]
    data = [diag] + data
    M = coo_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(N, N)).tocsc()
    return spsolve(M, rhs)


def _gradient(sol, hh, nb, bval):
    """The temperature's gradient at the nodes, second order on the uneven stencil.

    Parameters
    ----------
    sol : (N,) float
        Temperatures.
    hh : (4, N) float
        Link lengths.
    nb, bval : (4, N) int, (4, N) float
        Unknown at each link's far end, or -1 and the boundary value there.

    Returns
    -------
    (N, 2) float
        ``(du/dx, du/dy)``.
    """
    nbval = np.where(nb >= 0, sol[np.clip(nb, 0, None)], bval)      # (4, N)
    g = np.zeros((len(sol), 2))
    for axis, (dp, dm) in enumerate(((0, 1), (2, 3))):
        hp_, hm = hh[dp], hh[dm]
        g[:, axis] = (hm ** 2 * (nbval[dp] - sol) + hp_ ** 2 * (sol - nbval[dm])) / (hp_ * hm * (hp_ + hm))
    return g


def _nearest_filled(ins, jj, ii, g):
    """Node values on the whole grid, outside the region those of the nearest node in it.

    Parameters
    ----------
    ins : (ny, nx) bool
    jj, ii : (N,) int
        The region's nodes.
    g : (N, 2) float
        Their values.

    Returns
    -------
    (ny, nx, 2) float
    """
    from scipy.ndimage import distance_transform_edt

    _, (nj, ni) = distance_transform_edt(~ins, return_indices=True)
    grad = np.zeros(ins.shape + (2,))
    grad[jj, ii] = g
    return grad[nj, ni]


def _region(P, Q, closed):
    """Boundary polylines and the inside test of the gap between ``P`` (0) and ``Q`` (1)."""
    if closed:
        inP = bool(point_in_polygon(Q, P).mean() > 0.5)    # Q inside P (a touch may put a
        inQ = bool(point_in_polygon(P, Q).mean() > 0.5)    # point on the other curve)
        if not (inP or inQ):
            raise CompatibilityError("hp: the loops neither cross nor nest; there is no gap "
                                     "between them to carry heat")
        outer, inner = (P, Q) if inP else (Q, P)

        def inside(x):
            return point_in_polygon(x, outer) & ~point_in_polygon(x, inner)

        return [np.vstack([P, P[:1]]), np.vstack([Q, Q[:1]])], inside
    poly = np.vstack([P, Q[::-1][1:-1]])

    def inside(x):
        return point_in_polygon(x, poly)

    return [P, Q], inside


def _trace_piece(P, Q, closed, spacing):
    """Heat trajectories from the samples of ``P`` to ``Q``: (TIME_SAMPLES, len(P), 2)."""
    bounds, inside = _region(P, Q, closed)
    span = float(np.ptp(np.vstack([P, Q]), axis=0).max())
    on_q, to_q = closest_points(P, Q, closed=closed)[:2]   # each sample's foot on Q, distance
    if not closed and np.max(to_q) <= OVERLAP_REL * spacing:
        return np.broadcast_to(P, (TIME_SAMPLES,) + P.shape).copy()   # a shared stretch: static
    try:
        xs, ys, _, grad = heat_field(bounds, [0.0, 1.0], inside, spacing=spacing)
    except CompatibilityError:  # a lune thinner than the grid: closest points, straight
        foot = on_q
        w = np.linspace(0.0, 1.0, TIME_SAMPLES)[:, None, None]
        return (1 - w) * P[None] + w * foot[None]
    du = 1.0 / ((TIME_SAMPLES - 1) * HP_SUBSTEPS)
    # no sub-step longer than a quarter of the pair's size
    velocity = _heat_velocity(xs, ys, grad, spacing, 0.25 * span / du)
    S = _end_on_q(_integrate_levels(velocity, P, du), inside, Q, closed)   # (T, k, 2)
    # pairs on both curves (crossings, shared end points) do not move
    still = to_q <= OVERLAP_REL * spacing
    S[:, still] = P[still]
    return S


def _heat_velocity(xs, ys, grad, spacing, cap):
    """The velocity ``dx/du = grad u / |grad u|^2`` of the level sets, from the grid.

    Parameters
    ----------
    xs, ys : (nx,), (ny,) float
    grad : (ny, nx, 2) float
        :func:`heat_field`.
    spacing : float
        Grid spacing (the floor of ``|grad u|^2`` is ``ABS_ZERO / spacing^2``).
    cap : float
        The highest speed.

    Returns
    -------
    callable
        ``velocity(x (k, 2)) -> (k, 2)``, the gradient interpolated bilinearly at the
        points clipped to the grid.
    """
    from scipy.interpolate import RegularGridInterpolator

    gi = [RegularGridInterpolator((ys, xs), grad[..., c], bounds_error=False, fill_value=None)
          for c in (0, 1)]
    lo = np.array([xs[0], ys[0]])
    hi = np.array([xs[-1], ys[-1]])

    def f(x):
        x = np.clip(x, lo, hi)
        yx = x[:, ::-1]
        g = np.column_stack([gi[0](yx), gi[1](yx)])
        g2 = np.maximum(np.einsum("ij,ij->i", g, g), ABS_ZERO / spacing ** 2)
        v = g / g2[:, None]
        sp = np.linalg.norm(v, axis=1, keepdims=True)
        return v * np.minimum(1.0, cap / np.maximum(sp, ABS_ZERO))

    return f


def _integrate_levels(f, P, du):
    """RK4 in ``u`` from ``P`` (``u = 0``), ``HP_SUBSTEPS`` per level step.

    Parameters
    ----------
    f : callable
        :func:`_heat_velocity`.
    P : (k, 2) float
    du : float
        The sub-step, ``1 / ((TIME_SAMPLES - 1) HP_SUBSTEPS)``.

    Returns
    -------
    (TIME_SAMPLES, k, 2) float
        The points at ``u = j / (TIME_SAMPLES - 1)``.
    """
    steps = (TIME_SAMPLES - 1) * HP_SUBSTEPS
    x = P.copy()
    out = [x.copy()]
    for s in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * du * k1)
        k3 = f(x + 0.5 * du * k2)
        k4 = f(x + du * k3)
        x = x + du / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (s + 1) % HP_SUBSTEPS == 0:
            out.append(x.copy())
    return np.stack(out)


def _end_on_q(S, inside, Q, closed):
    """Trajectories ended where they first leave the gap (they reached ``Q``), at their foot.

    Parameters
    ----------
    S : (T, k, 2) float
        Points of the trajectories at the level steps.
    inside : callable
        The gap's test.
    Q : (m, 2) float
    closed : bool

    Returns
    -------
    (T, k, 2) float
        From the first step outside the gap on (the last step if none), the closest point
        on ``Q`` to the point there.
    """
    T, k = S.shape[:2]
    ins = inside(S[1:].reshape(-1, 2)).reshape(T - 1, k)
    left = ~ins
    first = np.where(left.any(axis=0), np.argmax(left, axis=0) + 1, T - 1)   # (k,)
    end = S[first, np.arange(k)]
    foot = closest_points(end, Q, closed=closed)[0]
    later = np.arange(T)[:, None] >= first[None, :]
    return np.where(later[..., None], foot[None], S)


def heat_propagation(P, Q, *, closed=None, samples=None, names=("P", "Q")) -> Morph:
    """Heat Propagation (HP, paper section 2): trajectories along the gradient of steady heat.

    Parameters
    ----------
    P, Q, closed, samples, names
        As for :func:`slicerecon.morph.morphs.correspond` (``samples=None``: a common spacing).

    Returns
    -------
    Morph
        One pair per sample of ``P``; its trajectory follows ``grad u`` of the steady heat
        ``u`` in the gap (``u = 0`` on ``P``, ``1`` on ``Q``; :func:`heat_field` on a grid of
        spacing the mean curve length over ``HP_GRID_DIVISIONS``), integrated by RK4 in ``u``
        (``dx/du = grad u / |grad u|^2``, so the point at ``u = t`` is on the level set
        ``u = t``) and ended on ``Q``: ``q`` is where it lands.  ``path.at_time(t)`` gives the
        level sets, ``trajectory(t)`` the points at uniform arc length.  Crossing curves (loops
        or strokes) are cut into stroke pairs, one lune each.

    Raises
    ------
    CompatibilityError
        Loops that neither cross nor nest (no gap between them).

    Notes
    -----
    Between concentric circles of radii ``r1`` (``P``) and ``r2`` (``Q``) the steady heat is
    ``u = log(r / r1) / log(r2 / r1)``: the trajectories are radial and the level set
    ``u = t`` is the circle of radius ``r1 (r2 / r1)^t``.

    Examples
    --------
    >>> t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    >>> c = np.column_stack([np.cos(t), np.sin(t)])
    >>> mo = heat_propagation(c, 2 * c, samples=False)
    >>> r = np.linalg.norm(mo.path.at_time(0.5), axis=1)
    >>> bool(np.abs(r - np.sqrt(2)).max() < 0.02)
    True
    """
    P, Q, closed, resampled = _inputs(P, Q, closed, samples, names, equal=False)
    LP, LQ = curve_length(P, closed=closed), curve_length(Q, closed=closed)
    grid = 0.5 * (LP + LQ) / HP_GRID_DIVISIONS
    h = _spacing(P, Q, closed)
    pieces = split_at_crossings(P, Q, closed=closed)
    if pieces is None:
        S = _trace_piece(P, Q, closed, grid)
        Pm, Qm = P, Q
    else:
        pieces = _resampled_pieces(pieces, h, equal=False)
        S = _join([_trace_piece(a, b, False, grid) for a, b in pieces], closed)
        Pm, Qm = _join([a for a, _ in pieces], closed), _join([b for _, b in pieces], closed)
        resampled = True
    return _frames_morph("hp", Pm, Qm, closed, S, resampled)

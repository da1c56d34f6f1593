"""Reading 2D curves from files and writing morph frames.

Curves are read from

* ``.csv`` / ``.txt``: one ``x, y`` point per row (commas or white space; a header row and
  ``#`` comments are skipped);
* ``.npy``: an ``(n, 2)`` array;
* ``.svg``: the first ``<path>``, ``<polygon>`` or ``<polyline>`` element; path commands
  ``M L H V C S Q T Z`` (and their relative forms) are read, curved segments flattened into
  ``BEZIER_STEPS`` points each.  SVG's ``y`` axis points down; it is flipped so that curves
  keep their orientation seen with ``y`` up (a counter-clockwise loop on screen stays
  counter-clockwise).

Frames are written as ``.svg`` (the two curves, the in-between frames and the trajectories,
in the manner of the paper's figure 4), ``.npy`` (a ``(frames, k, 2)`` array) or ``.csv``
(``frame,x,y`` rows).  Every file is written to a temporary name and renamed when complete,
so no half-written output is left behind.
"""

from __future__ import annotations

import re
from pathlib import Path as FsPath

import numpy as np

from ..errors import InputFileError
from ..tolerances import ABS_ZERO, NUDGE_REL

__all__ = ["read_curve", "write_frames", "svg_document", "BEZIER_STEPS", "CURVE_SUFFIXES",
           "FRAME_SUFFIXES"]

#: Points per flattened SVG curve segment.
BEZIER_STEPS = 16
CURVE_SUFFIXES = (".csv", ".txt", ".npy", ".svg")
FRAME_SUFFIXES = (".svg", ".npy", ".csv")


# --------------------------------------------------------------------------------------------
# reading


def read_curve(path):
    """Read one curve from a file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    curve : (n, 2) float
        Points ``(x, y)``; a repeated closing point is dropped.
    closed : bool or None
        ``True`` for an SVG path ending in ``Z`` or a ``<polygon>``, or a point list whose last
        point repeats its first; ``False`` for an open SVG path or ``<polyline>``; ``None``
        when the file does not say (a ``.csv``/``.npy`` whose ends differ).

    Raises
    ------
    InputFileError
        Missing or unreadable file, unknown suffix, or no usable points; the message starts
        with the file name.
    """
    p = FsPath(path)
    name = str(path)
    suffix = p.suffix.lower()
    if suffix not in CURVE_SUFFIXES:
        raise InputFileError(f"{name}: unknown curve format {suffix or '(none)'!r}; expected one of "
                             f"{', '.join(CURVE_SUFFIXES)}")
    if not p.is_file():
        raise InputFileError(f"{name}: no such file")
    try:
        if suffix == ".npy":
            arr = np.load(p, allow_pickle=False)
            closed = None
        elif suffix == ".svg":
            arr, closed = _read_svg(p.read_text(encoding="utf-8", errors="replace"), name)
        else:
            arr = _read_table(p.read_text(encoding="utf-8", errors="replace"), name)
            closed = None
    except InputFileError:
        raise
    except (OSError, ValueError) as exc:
        raise InputFileError(f"{name}: cannot read: {str(exc).splitlines()[0] if str(exc) else exc!r}") from None
    arr = np.asarray(arr)
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.issubdtype(arr.dtype, np.number):
        raise InputFileError(f"{name}: expected (n, 2) points; got shape {arr.shape}")
    arr = arr.astype(float)
    if not np.all(np.isfinite(arr)):
        raise InputFileError(f"{name}: holds NaN or infinite coordinates")
    if len(arr) < 2:
        raise InputFileError(f"{name}: needs at least 2 points; got {len(arr)}")
    if len(arr) > 3 and np.allclose(arr[0], arr[-1], rtol=0, atol=NUDGE_REL * max(1.0, np.abs(arr).max())):
        arr = arr[:-1]
        closed = True if closed is None else closed
    return np.ascontiguousarray(arr), closed


def _read_table(text: str, name: str) -> np.ndarray:
    rows = []
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = [x for x in re.split(r"[,\s;]+", line) if x]
        try:
            vals = [float(x) for x in parts]
        except ValueError:
            if not rows:
                continue  # a header
            raise InputFileError(f"{name}: line {lineno}: not a number in {line!r}") from None
        if len(vals) != 2:
            raise InputFileError(f"{name}: line {lineno}: expected 2 values (x, y); got {len(vals)}")
        rows.append(vals)
    if not rows:
        raise InputFileError(f"{name}: no points")
    return np.array(rows, dtype=float)


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_TOKEN = re.compile(rf"([MmLlHhVvCcSsQqTtZzAa])|({_NUM})")


def _read_svg(text: str, name: str):
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise InputFileError(f"{name}: not valid SVG/XML: {exc}") from None
    for el in root.iter():
        tag = el.tag.rsplit("}", 1)[-1]
        if tag == "path" and el.get("d"):
            pts, closed = _parse_path_d(el.get("d"), name)
            break
        if tag in ("polygon", "polyline") and el.get("points"):
            vals = [float(v) for v in re.findall(_NUM, el.get("points"))]
            if len(vals) % 2:
                raise InputFileError(f"{name}: <{tag}> has an odd number of coordinates")
            pts = np.array(vals, dtype=float).reshape(-1, 2)
            closed = tag == "polygon"
            break
    else:
        raise InputFileError(f"{name}: no <path>, <polygon> or <polyline> element")
    pts = np.asarray(pts, dtype=float)
    pts[:, 1] = -pts[:, 1]  # SVG y points down
    return pts, closed


def _parse_path_d(d: str, name: str):
    toks = _TOKEN.findall(d)
    pts: list = []
    cur = np.zeros(2)
    start = np.zeros(2)
    last_ctrl = None
    closed = False
    cmd = None
    i = 0

    def take(k):
        nonlocal i
        if i + k > len(toks) or any(toks[j][1] == "" for j in range(i, i + k)):
            raise InputFileError(f"{name}: malformed path data near command {cmd!r}")
        vals = [float(toks[j][1]) for j in range(i, i + k)]
        i += k
        return vals

    def bez(ctrl):
        u = np.linspace(0, 1, BEZIER_STEPS + 1)[1:, None]
        c = np.asarray(ctrl)
        if len(c) == 3:
            return (1 - u) ** 2 * c[0] + 2 * u * (1 - u) * c[1] + u ** 2 * c[2]
        return ((1 - u) ** 3 * c[0] + 3 * u * (1 - u) ** 2 * c[1] + 3 * u ** 2 * (1 - u) * c[2]
                + u ** 3 * c[3])

    while i < len(toks):
        c, num = toks[i]
        if c:
            cmd = c
            i += 1
            if c in "Zz":
                closed = True
                cur = start.copy()
                continue
        elif cmd is None:
            raise InputFileError(f"{name}: path data must start with a command")
        rel = cmd.islower()
        base = cur if rel else np.zeros(2)
        C = cmd.upper()
        if C == "M":
            x, y = take(2)
            cur = base + (x, y)
            start = cur.copy()
            if pts:
                break  # only the first subpath
            pts.append(cur.copy())
            cmd = "l" if rel else "L"
        elif C == "L":
            x, y = take(2)
            cur = base + (x, y)
            pts.append(cur.copy())
        elif C == "H":
            (x,) = take(1)
            cur = np.array([cur[0] + x if rel else x, cur[1]])
            pts.append(cur.copy())
        elif C == "V":
            (y,) = take(1)
            cur = np.array([cur[0], cur[1] + y if rel else y])
            pts.append(cur.copy())
        elif C == "C":
            v = take(6)
            c1, c2, e = base + v[0:2], base + v[2:4], base + v[4:6]
            pts.extend(bez([cur, c1, c2, e]))
            last_ctrl, cur = c2, e
            continue
        elif C == "S":
            v = take(4)
            c1 = 2 * cur - last_ctrl if last_ctrl is not None else cur
            c2, e = base + v[0:2], base + v[2:4]
            pts.extend(bez([cur, c1, c2, e]))
            last_ctrl, cur = c2, e
            continue
        elif C == "Q":
            v = take(4)
            c1, e = base + v[0:2], base + v[2:4]
            pts.extend(bez([cur, c1, e]))
            last_ctrl, cur = c1, e
            continue
        elif C == "T":
            v = take(2)
            c1 = 2 * cur - last_ctrl if last_ctrl is not None else cur
            e = base + v
            pts.extend(bez([cur, c1, e]))
            last_ctrl, cur = c1, e
            continue
        elif C == "A":
            raise InputFileError(f"{name}: SVG arc commands (A) are not supported; flatten the path")
        last_ctrl = None
    if len(pts) < 2:
        raise InputFileError(f"{name}: path has fewer than 2 points")
    pts = np.array(pts, dtype=float)
    # drop consecutive duplicates (e.g. an explicit line back to the start before Z)
    keep = np.concatenate([[True], np.any(np.abs(np.diff(pts, axis=0)) > 0, axis=1)])
    pts = pts[keep]
    if closed and len(pts) > 1 and np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]
    return pts, closed


# --------------------------------------------------------------------------------------------
# writing


def _atomic_write(path: FsPath, write):
    """``write(tmp)`` to a temporary file beside ``path``, renamed onto it on success."""
    from .meshes import atomic_path

    with atomic_path(path) as tmp:
        write(str(tmp))


def svg_document(frames, *, P=None, Q=None, closed=True, trajectories=None, size=640) -> str:
    """An SVG drawing of a morph in the manner of the paper's figure 4.

    Parameters
    ----------
    frames : (F, k, 2) float
        In-between curves (``y`` up).
    P, Q : (n, 2), (m, 2) float, optional
        The two curves, drawn thick (blue and green).
    closed : bool
        Draw curves as loops.
    trajectories : (T, j, 2) float, optional
        Trajectory polylines sampled at ``T`` times, for ``j`` pairs (drawn thin red).
    size : int
        Width of the drawing in pixels.

    Returns
    -------
    str
    """
    frames = np.asarray(frames, dtype=float)
    allpts = [frames.reshape(-1, 2)]
    for c in (P, Q):
        if c is not None:
            allpts.append(np.asarray(c, float))
    if trajectories is not None:
        allpts.append(np.asarray(trajectories, float).reshape(-1, 2))
    pts = np.vstack(allpts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = max(float((hi - lo).max()), ABS_ZERO)
    pad = 0.05 * span
    scale = size / (span + 2 * pad)
    w = (hi[0] - lo[0] + 2 * pad) * scale
    h = (hi[1] - lo[1] + 2 * pad) * scale

    def xy(c):
        x = (c[:, 0] - lo[0] + pad) * scale
        y = (hi[1] - c[:, 1] + pad) * scale
        return " ".join(f"{a:.3f},{b:.3f}" for a, b in zip(x, y))

    def poly(c, style, loop):
        tag = "polygon" if loop else "polyline"
        return f'<{tag} points="{xy(c)}" fill="none" {style}/>'

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w:.1f}" height="{h:.1f}" '
           f'viewBox="0 0 {w:.3f} {h:.3f}">',
           '<rect width="100%" height="100%" fill="white"/>']
    if trajectories is not None:
        out.append('<g stroke="#d62728" stroke-width="0.6" opacity="0.8">')
        for j in range(np.asarray(trajectories).shape[1]):
            out.append(poly(np.asarray(trajectories)[:, j], "", False))
        out.append("</g>")
    out.append('<g stroke="#444444" stroke-width="1">')
    for f in frames:
        out.append(poly(f, "", closed))
    out.append("</g>")
    if P is not None:
        out.append(poly(np.asarray(P, float), 'stroke="#1f77b4" stroke-width="2.5"', closed))
    if Q is not None:
        out.append(poly(np.asarray(Q, float), 'stroke="#2ca02c" stroke-width="2.5"', closed))
    out.append("</svg>")
    return "\n".join(out) + "\n"


def write_frames(path, frames, *, P=None, Q=None, closed=True, trajectories=None) -> None:
    """Write morph frames to ``.svg``, ``.npy`` or ``.csv`` (chosen by the suffix).

    Parameters
    ----------
    path : str or os.PathLike
    frames : (F, k, 2) float
        In-between curves.
    P, Q, closed, trajectories
        For SVG only; see :func:`svg_document`.

    Raises
    ------
    InputFileError
        Unknown suffix or missing output folder (the message names the file).
    """
    from .meshes import check_output_path

    p = check_output_path(path, suffixes=FRAME_SUFFIXES, what="output")
    suffix = p.suffix.lower()
    frames = np.asarray(frames, dtype=float)
    if suffix == ".npy":
        def w(tmp):
            # a file object: given a name not ending in ".npy" (as "OUT.NPY"), np.save
            # would write to that name + ".npy" instead
            with open(tmp, "wb") as fh:
                np.save(fh, frames)

        _atomic_write(p, w)
    elif suffix == ".csv":
        F, k, _ = frames.shape
        table = np.column_stack([np.repeat(np.arange(F), k), frames.reshape(-1, 2)])

        def w(tmp):
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write("frame,x,y\n")
                np.savetxt(fh, table, fmt=["%d", "%.17g", "%.17g"], delimiter=",")

        _atomic_write(p, w)
    else:
        doc = svg_document(frames, P=P, Q=Q, closed=closed, trajectories=trajectories)
        _atomic_write(p, lambda tmp: FsPath(tmp).write_text(doc, encoding="utf-8"))

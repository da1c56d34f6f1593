"""Tables and figures of ``slicerecon compare``, in the manner of the paper's figures 11-13.

Everything here formats or draws values that :mod:`slicerecon.cli.compare` computed: the
records of a comparison (one dict per method) and the arrays of the morphs (in-between
curves, trajectories, surfaces).  Nothing is measured here.  matplotlib (2D) and pyvista
(3D, off-screen) load inside the functions that draw.

Coordinates are drawn as given (mm for slice contours), with equal axes; curve ``P`` is
drawn blue, ``Q`` green, the in-between curves grey, as in the paper.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

__all__ = ["COLUMNS", "DEFINITIONS", "METHOD_COLOURS", "format_value", "table_cells",
           "definitions", "jsonable", "row_name", "markdown_report", "write_json",
           "write_text", "plot_curves", "plot_trajectories", "render_surface", "plot_bars",
           "paper_figure"]

#: Columns of the comparison table: key in a record's ``"values"``, header, unit.
COLUMNS = {
    "travel": ("travel", "mm"),
    "distortion": ("distortion", ""),
    "stretch": ("stretch", "mm"),
    "acceleration": ("acceleration", ""),
    "area": ("surface area", "mm^2"),
    "mean_sq_curvature": ("avg H^2", "1/mm^2"),
    "max_sq_curvature": ("max H^2", "1/mm^2"),
    "mesh_area": ("mesh area", "mm^2"),
    "mesh_volume": ("mesh volume", "mm^3"),
    "mesh_mean_sq_H": ("mesh avg H^2", "1/mm^2"),
    "mesh_max_sq_H": ("mesh max H^2", "1/mm^2"),
    "mean_distance": ("mean dist", "mm"),
    "hd95": ("HD95", "mm"),
    "hausdorff": ("Hausdorff", "mm"),
    "abs_volume_error": ("abs volume error", "mm^3"),
    "seconds": ("time", "s"),
}

#: What each column measures, printed below the tables (the unit is in :data:`COLUMNS`).
DEFINITIONS = {
    "travel": "2D morph, mean over the sampled points of P and of Q of the length of each "
              "point's trajectory from P to Q (paper 5.2); lower moves less",
    "distortion": "2D morph, mean of 1/cos(theta) - 1, theta the angle between a point's "
                  "velocity and the normal of the in-between curve it is on (paper 5.2); 0 "
                  "when every point moves along the normal",
    "stretch": "2D morph, total variation over time of the lengths of the segments between "
               "neighbouring sampled points, the mean of the sums from P and from Q "
               "(paper 5.2); 0 for a rigid motion",
    "acceleration": "2D morph, local acceleration (unsteadiness): how unevenly neighbouring "
                    "points move, from the space-time triangles beside each trajectory step "
                    "(paper 5.2, figure 8); 0 for a rigid translation",
    "area": "2D morph, area of the surface made by stacking the in-between curves linearly "
            "in z over the slice spacing (paper 5.3)",
    "mean_sq_curvature": "2D morph, area-weighted mean of the squared mean curvature H^2 "
                         "over the interior vertices of that stacked surface (paper 5.3)",
    "max_sq_curvature": "2D morph, largest H^2 over the interior vertices of that stacked "
                        "surface (paper 5.3)",
    "mesh_area": "3D surface, total area of the reconstructed mesh (libigl)",
    "mesh_volume": "3D surface, enclosed (signed) volume of the mesh; not a deficiency, so "
                   "not normalised",
    "mesh_mean_sq_H": "3D surface, area-weighted mean of the squared mean curvature H^2 over "
                      "the mesh's vertices (cotangent Laplacian, mixed Voronoi areas)",
    "mesh_max_sq_H": "3D surface, largest H^2 over the mesh's vertices",
    "mean_distance": "3D surface against --truth, mean symmetric surface distance: the mean "
                     "of the distances from points sampled on each surface to the other "
                     "(4 samples per mm^2, both directions)",
    "hd95": "3D surface against --truth, 95 % Hausdorff distance: the larger of the two "
            "directions' 95th percentiles of those distances",
    "hausdorff": "3D surface against --truth, Hausdorff distance: the largest of those "
                 "distances",
    "abs_volume_error": "3D surface against --truth, |volume - truth volume|",
    "seconds": "wall time of the method (for a 2D morph, summed over the slice pairs); not "
               "normalised",
}

#: One colour per method in the figures, each distinct from the others (the ten of
#: matplotlib's ``tab10``, then two more of as different a hue; beyond twelve methods the
#: light shades of ``tab20`` follow).
METHOD_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                  "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#000000", "#b8860b")

_P_COLOUR, _Q_COLOUR, _MID_COLOUR = "#1f5fbf", "#2a9d3a", "#888888"


def format_value(v) -> str:
    """A number in 4 significant digits, ``-`` for ``None``, as is for text."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        if v == 0:
            return "0"
        return f"{v:.4g}"
    return str(v)


def jsonable(x):
    """Plain JSON values: numpy scalars and arrays to Python, non-finite floats to ``None``.

    >>> jsonable({"a": np.float64(1.5), 2: [np.int32(3), float("nan")], "b": np.bool_(True)})
    {'a': 1.5, '2': [3, None], 'b': True}
    """
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    return x


def row_name(record: dict) -> str:
    """A record's name in the tables: its method, and the method that made its surface
    where that is another (a loft that fell back to ``sbi`` or ``mc``).

    >>> row_name({"method": "circular", "made_by": "sbi"}), row_name({"method": "mc"})
    ('circular (made by sbi)', 'mc')
    """
    made = record.get("made_by")
    return record["method"] + (f" (made by {made})" if made and made != record["method"] else "")


def _atomic_write_bytes(path: Path, data: bytes) -> Path:
    from ..io.meshes import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path, text: str) -> Path:
    """Write a text file atomically (a half-written file never appears)."""
    return _atomic_write_bytes(Path(path), text.encode("utf-8"))


def write_json(path, obj) -> Path:
    """Write ``obj`` as indented JSON atomically."""
    return write_text(path, json.dumps(obj, indent=2, sort_keys=False, allow_nan=True) + "\n")


def _cell(text) -> str:
    r"""Text for one Markdown table cell: ``|`` escaped and line breaks joined, so that no
    cell can split into two (a row then has as many cells as the header).

    >>> print(_cell("a | b" + chr(10) + "c"))
    a \| b c
    """
    return " ".join(str(text).split()).replace("|", "\\|")


def table_cells(line: str) -> list[str]:
    r"""The cells of one Markdown table line, as a Markdown reader splits them: on ``|``
    not escaped by a backslash, without the outer pipes.

    >>> print(table_cells(r"| a | b \| c |  |"))
    ['a', 'b \\| c', '']
    """
    import re

    inner = line.strip()
    inner = inner[1:] if inner.startswith("|") else inner
    inner = inner[:-1] if inner.endswith("|") and not inner.endswith("\\|") else inner
    return [c.strip() for c in re.split(r"(?<!\\)\|", inner)]


def definitions(columns, *, normalised: bool = False) -> list[str]:
    """Markdown lines below a table: each column's definition and unit (:data:`DEFINITIONS`).

    >>> definitions(["hausdorff"])[1].split(":")[0]
    '- **Hausdorff** (mm)'
    """
    lines = ["Measures (lower is better in every one but the volume):" if not normalised
             else "Each cell is the method's value divided by the best (smallest) value of "
                  "its column over the methods that have one: 1 is the best method, 2 twice "
                  "its value; no unit. A value of 0 as the best gives 1 to the methods with 0 "
                  "and inf to the others; - : the measure does not apply to the method."]
    if normalised:
        return lines
    for c in columns:
        name, unit = COLUMNS[c]
        lines.append(f"- **{name}** ({unit or 'no unit'}): {DEFINITIONS[c]}")
    return lines


def values_table(records, columns) -> list[str]:
    """Markdown lines of a table of the records' values: a row per method, a column per key.

    Parameters
    ----------
    records : list of dict
        As in ``report.json``: ``"method"``, ``"ok"``, ``"error"``, ``"values"``, and
        ``"made_by"`` for a surface (see :func:`row_name`).
    columns : sequence of str
        Keys of :data:`COLUMNS`; headed by name and unit, cells by :func:`format_value`.
        A failed method's row says why.

    >>> values_table([{"method": "linear", "ok": True, "values": {"travel": 12.345678}}],
    ...              ["travel"])
    ['| method | travel (mm) |', '|---|---|', '| linear | 12.35 |']
    """
    head = ["method"] + [f"{COLUMNS[c][0]}" + (f" ({COLUMNS[c][1]})" if COLUMNS[c][1] else "")
                         for c in columns]
    lines = ["| " + " | ".join(_cell(h) for h in head) + " |", "|" + "---|" * len(head)]
    for r in records:
        if not r["ok"]:
            cells = [r["method"], f"failed: {r['error']}"] + ["-"] * (len(columns) - 1)
        else:
            cells = [row_name(r)] + [format_value(r["values"].get(c)) for c in columns]
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return lines


def normalised_table(records, columns) -> list[str]:
    """Markdown lines of a table of the records' values divided by the best method's.

    As :func:`values_table`, from each record's ``"normalised"``, in 3 significant digits
    (1 = best, lower is better), with no unit; failed methods are left out.

    >>> normalised_table([{"method": "hp", "ok": True, "normalised": {"travel": 1.0123}},
    ...                   {"method": "x", "ok": False, "error": "no"}], ["travel"])
    ['| method | travel |', '|---|---|', '| hp | 1.01 |']
    """
    lines = ["| method | " + " | ".join(_cell(COLUMNS[c][0]) for c in columns) + " |",
             "|" + "---|" * (len(columns) + 1)]
    for r in records:
        if not r["ok"]:
            continue
        cells = []
        for c in columns:
            v = r["normalised"].get(c)
            cells.append("-" if v is None else ("inf" if v == float("inf") else f"{v:.3g}"))
        lines.append(f"| {_cell(row_name(r))} | " + " | ".join(cells) + " |")
    return lines


def markdown_report(report: dict) -> str:
    """The comparison as Markdown: a table of values and a table normalised to the best.

    Parameters
    ----------
    report : dict
        As ``slicerecon compare`` writes to ``report.json``: ``"input"``, ``"mode"``,
        ``"columns"`` (keys of :data:`COLUMNS` in use), ``"records"`` (one per method with
        ``"method"``, ``"ok"``, ``"error"``, ``"values"``, ``"normalised"``,
        ``"compatibility"``, ``"problems"``, and for a surface ``"made_by"``, the method that
        made it, named in the tables where it is not ``"method"``; the checks then say why,
        from ``"compatibility"``) and ``"notes"``.

    Returns
    -------
    str
    """
    cols = report["columns"]
    recs = report["records"]
    lines = [f"# slicerecon compare: {report['input']}", ""]
    for note in report.get("notes", []):
        lines.append(f"- {note}")
    if report.get("notes"):
        lines.append("")
    lines += ["## Values", ""] + values_table(recs, cols) + [""] + definitions(cols)
    norm_cols = [c for c in cols if c in report.get("normalised_columns", cols) and c != "seconds"]
    if norm_cols:
        lines += ["", "## Normalised to the best method (1 = best; lower is better)", ""]
        lines += normalised_table(recs, norm_cols) + [""]
        lines += definitions(norm_cols, normalised=True)
    figures = [Path(f).name for f in report.get("files", [])
               if Path(f).name in ("bars.png", "figure.png")]
    if figures:
        lines += ["", "## Figures", ""]
        if "bars.png" in figures:
            lines.append("- `bars.png`: a bar per method and measure, the value divided by the "
                         "largest (worst) value of that measure over the methods, so that the "
                         "worst method's bar reaches 1 and every measure has the same scale "
                         "(the paper's bar charts); the table above divides by the best "
                         "instead. No bar: the measure does not apply to the method (a "
                         "volumetric method has no 2D morph).")
        if "figure.png" in figures:
            lines.append("- `figure.png`: per 2D morph, as the paper's figures 11-13: the "
                         "in-between curves from P (blue) to Q (green) in grey, the "
                         "trajectories in red, and the stacked surface; x and y in mm, "
                         "equal axes.")
    extra = [r for r in recs if r["ok"] and (r.get("compatibility") or r.get("problems"))]
    if extra:
        lines += ["", "## Checks", ""]
        for r in extra:
            bits = []
            if r.get("compatibility"):
                bits.append(r["compatibility"])
            if r.get("problems"):
                bits.append("mesh: " + "; ".join(r["problems"]))
            elif r.get("mesh_ok") is not None:
                bits.append("mesh passes every invariant" if r["mesh_ok"] else "mesh fails a check")
            lines.append(f"- **{r['method']}**: " + _cell("; ".join(bits)))
    failed = [r for r in recs if not r["ok"]]
    if failed:
        lines += ["", "## Failed", ""]
        lines += [f"- **{r['method']}**: {_cell(r['error'])}" for r in failed]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------
# 2D figures (matplotlib)
# --------------------------------------------------------------------------------------

def _loop(c, closed):
    return np.vstack([c, c[:1]]) if closed else c


def _draw_curves(ax, frames, P, Q, closed, *, every: int = 1):
    for f in frames[1:-1][::every]:
        ax.plot(*_loop(f, closed).T, color=_MID_COLOUR, lw=0.6)
    ax.plot(*_loop(P, closed).T, color=_P_COLOUR, lw=1.4)
    ax.plot(*_loop(Q, closed).T, color=_Q_COLOUR, lw=1.4)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _draw_trajectories(ax, X, P, Q, closed, *, every: int = 1):
    T = X[:, ::every]
    ax.plot(T[..., 0], T[..., 1], color="#c0392b", lw=0.5)
    ax.plot(*_loop(P, closed).T, color=_P_COLOUR, lw=1.4)
    ax.plot(*_loop(Q, closed).T, color=_Q_COLOUR, lw=1.4)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _figure(path, draw, *, title=None, size=(4, 4), dpi=100):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=size)
    draw(ax)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    _save(fig, path, dpi)
    plt.close(fig)
    return Path(path)


def _save(fig, path, dpi):
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    _atomic_write_bytes(Path(path), buf.getvalue())


def plot_curves(path, frames, P, Q, *, closed: bool, title=None):
    """PNG of the morph curves: ``P`` (blue), ``Q`` (green), the in-between frames (grey).

    Parameters
    ----------
    path : str or Path
    frames : (n, k, 2) float
        In-between curves, ``frames[0]`` on ``P`` and ``frames[-1]`` on ``Q``.
    P, Q : (a, 2), (b, 2) float
    closed : bool
    title : str, optional
    """
    return _figure(path, lambda ax: _draw_curves(ax, frames, P, Q, closed), title=title)


def plot_trajectories(path, X, P, Q, *, closed: bool, title=None, max_lines: int = 120):
    """PNG of the trajectories ``X`` (T, k, 2), at most ``max_lines`` of them, over ``P`` and ``Q``."""
    every = max(1, X.shape[1] // max_lines)
    return _figure(path, lambda ax: _draw_trajectories(ax, X, P, Q, closed, every=every), title=title)


def render_surface(path, V, F, *, title=None, size=(480, 400), color="#e9dcc0", view="iso"):
    """PNG of a triangle mesh rendered off-screen with pyvista.

    Parameters
    ----------
    path : str or Path
    V : (n, 3) float
    F : (m, 3) int
    title : str, optional
    size : (int, int)
        Window size in pixels.
    view : {"iso", "side"}
        Camera: an isometric view from above the +x+y side, or from -y.
    """
    import pyvista as pv

    try:
        from vtkmodules.vtkCommonCore import vtkLogger

        vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)
    except ImportError:  # pragma: no cover - older VTK
        pass
    from ..io.meshes import atomic_path
    from ..mesh.base import polydata

    mesh = polydata(V, F)
    pl = pv.Plotter(off_screen=True, window_size=list(size))
    pl.set_background("white")
    pl.add_mesh(mesh, color=color, smooth_shading=True, show_edges=False, ambient=0.35,
                diffuse=0.7, specular=0.15)
    if title:
        pl.add_text(title, font_size=10, color="black")
    if view == "side":
        pl.view_xz()
    else:
        pl.view_isometric()
    pl.camera.zoom(1.2)
    try:
        with atomic_path(path) as tmp:
            pl.screenshot(str(tmp))
    finally:
        pl.close()
    return Path(path)


def _draw_bars(ax, methods, bars: dict, columns):
    nm, nc = len(methods), len(columns)
    colours = _method_colours(nm)
    width = 0.8 / max(nm, 1)
    x = np.arange(nc)
    for i, m in enumerate(methods):
        vals = [bars[m].get(c) for c in columns]
        h = [0.0 if v is None or not math.isfinite(v) else v for v in vals]
        ax.bar(x + (i - (nm - 1) / 2) * width, h, width, label=m, color=colours[i])
    ax.set_xticks(x)
    ax.set_xticklabels([COLUMNS[c][0] for c in columns], rotation=30, ha="right", fontsize=8)
    ax.set_ylim(0, 1.3)
    ax.set_yticks([0, 0.25, 0.5, 0.75, 1.0])
    ax.set_xlabel("measure (lower is better)", fontsize=8)
    ax.set_ylabel("value / largest over the methods", fontsize=8)
    ax.legend(fontsize=7, loc="upper left", ncol=min(nm, 8), frameon=False, handlelength=1.2,
              columnspacing=1.0)


def _method_colours(n: int) -> list:
    """``n`` colours, all different: :data:`METHOD_COLOURS`, then ``tab20``'s light shades.

    >>> c = _method_colours(16); len(set(c)) == 16
    True
    """
    import matplotlib

    light = [matplotlib.colors.to_hex(matplotlib.colormaps["tab20"](2 * i + 1))
             for i in range(10)]
    pool = list(METHOD_COLOURS) + light
    return [pool[i % len(pool)] for i in range(n)]


def plot_bars(path, methods, bars: dict, columns, *, title=None):
    """PNG of the measures as bars, each divided by its largest value over the methods (the
    worst method's bar is 1), one distinct colour per method (:func:`_method_colours`),
    the axes labelled.

    Parameters
    ----------
    methods : list of str
    bars : dict
        ``bars[method][column]``: the value over the largest value of that column (in
        ``[0, 1]``), as computed by ``slicerecon compare``.
    columns : list of str
        Keys of :data:`COLUMNS`.
    """
    w = max(5.0, 0.9 * len(columns) + 1.5)
    return _figure(path, lambda ax: _draw_bars(ax, methods, bars, columns), title=title,
                   size=(w, 3.6))


def paper_figure(path, panels, *, bars=None, bar_columns=(), title=None, dpi=72):
    """One figure as the paper's 11-13: per method a column with the morph curves (top),
    the trajectories (middle) and the stacked surface (bottom), and the normalised bars.

    Parameters
    ----------
    path : str or Path
    panels : list of dict
        One per method, in order: ``"method"``, ``"frames"`` (n, k, 2), ``"X"`` (T, k, 2)
        trajectories, ``"P"``, ``"Q"``, ``"closed"``, and ``"surface_png"`` (a rendered
        surface, :func:`render_surface`) or ``None``; a panel with ``"error"`` shows it.
    bars : dict, optional
        As :func:`plot_bars`; drawn as a last row.
    bar_columns : sequence of str
    title : str, optional
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    n = len(panels)
    rows = 4 if bars else 3
    fig = plt.figure(figsize=(2.2 * n + 0.4, 2.2 * 3 + (2.8 if bars else 0)))
    hr = [1, 1, 1] + ([1.25] if bars else [])
    gs = fig.add_gridspec(rows, n, height_ratios=hr, hspace=0.12, wspace=0.05)
    for j, pan in enumerate(panels):
        axes = [fig.add_subplot(gs[i, j]) for i in range(3)]
        axes[0].set_title(pan["method"], fontsize=10)
        if pan.get("error"):
            for ax in axes:
                ax.axis("off")
            axes[1].text(0.5, 0.5, "failed:\n" + _wrap(pan["error"], 28), ha="center", va="center",
                         fontsize=7, transform=axes[1].transAxes, color="#b00")
            continue
        if j == 0:  # the rows named once, at the left
            for ax, what in zip(axes, ("in-between curves", "trajectories", "stacked surface")):
                ax.text(-0.06, 0.5, what, rotation=90, ha="right", va="center", fontsize=9,
                        transform=ax.transAxes)
        every_f = max(1, (len(pan["frames"]) - 2) // 10)
        _draw_curves(axes[0], pan["frames"], pan["P"], pan["Q"], pan["closed"], every=every_f)
        every_t = max(1, pan["X"].shape[1] // 70)
        _draw_trajectories(axes[1], pan["X"], pan["P"], pan["Q"], pan["closed"], every=every_t)
        if pan.get("surface_png") and Path(pan["surface_png"]).is_file():
            axes[2].imshow(mpimg.imread(pan["surface_png"]))
        axes[2].axis("off")
    if bars:
        ax = fig.add_subplot(gs[3, :])
        _draw_bars(ax, [p["method"] for p in panels if not p.get("error")], bars, list(bar_columns))
    height = fig.get_size_inches()[1]
    if title:
        fig.suptitle(title, fontsize=12, y=1 - 0.12 / height, va="top")
    fig.subplots_adjust(left=0.05, right=0.99, top=1 - (0.8 if title else 0.3) / height,
                        bottom=(0.7 if bars else 0.1) / height)
    _save(fig, path, dpi)
    plt.close(fig)
    return Path(path)


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(str(text), width)[:6])

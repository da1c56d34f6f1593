"""``slicerecon compare``: many methods on one input, measured by the same code.

``slicerecon compare INPUT --methods a,b,... [--truth MESH] --out DIR`` runs every method on
the same input and writes ``DIR/report.json`` (one record per method), ``DIR/report.md`` (the
table, and each measure normalised to the best method as in the paper's bar charts) and PNG
figures.  INPUT is a segmented stack (anything :func:`slicerecon.io.volume.read_volume` reads):
the methods are the 3D reconstruction methods of :data:`slicerecon.reconstruct.METHODS`
(each mesh is checked and measured, and scored against ``--truth``), and every method that
is also a 2D morph of :data:`slicerecon.morph.morphs.MORPHS` is measured by the seven measures of
section 5 (:mod:`slicerecon.measure.measures`) on every 1-1 contour pair of consecutive slices, at
the slice spacing as the surface height, averaged over the pairs.  With ``--pair A B``
(two curve files) or ``--pair NAME`` (``offset_circles``, ``s_strokes``, ``apple_pear``: the
paper's figures 11-13) the methods are 2D morphs on that pair.  A method that fails is
recorded with its one-line error and the others go on.  A record's ``made_by`` is the method
that made its surface: where a loft could not loft the label and a volumetric method made
it, that method, with ``method_requested`` and ``loft_failed`` (why) beside it, and the
tables name it.

Units: mm, mm^2, mm^3, 1/mm^2, seconds.  All measures are "quality deficiencies": lower is
better, and the normalised value of a method is its value over the best (lowest) one.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import InputFileError, MethodError, SliceReconError
from ..errors import one_line as _one_line
from .common import EXIT_OK, fallback_note, print_error
from .report import jsonable

__all__ = ["add_parser", "run", "compare_pair", "compare_stack", "slice_pairs", "normalise",
           "BUILTIN_PAIRS", "PAIR_COLUMNS", "MESH_COLUMNS", "ACCURACY_COLUMNS"]

#: Built-in curve pairs (the paper's figures 11, 12 and 13).
BUILTIN_PAIRS = ("offset_circles", "s_strokes", "apple_pear")

#: Columns of a pair comparison: the seven measures, then the time.
PAIR_COLUMNS = ("travel", "distortion", "stretch", "acceleration", "area", "mean_sq_curvature",
                "max_sq_curvature", "seconds")

#: Mesh columns of a stack comparison.
MESH_COLUMNS = ("mesh_area", "mesh_volume", "mesh_mean_sq_H", "mesh_max_sq_H")

#: Accuracy columns (with ``--truth``).
ACCURACY_COLUMNS = ("mean_distance", "hd95", "hausdorff", "abs_volume_error")

#: Columns that are not normalised (a volume is not a deficiency; time is shown as is).
_NOT_NORMALISED = ("mesh_volume", "seconds")

#: At most this many 1-1 slice pairs per morph in a stack comparison (evenly chosen).
DEFAULT_MAX_PAIRS = 40


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------


def normalise(records, columns):
    """Add ``"normalised"`` (value / best) and ``"bars"`` (value / largest) to each record.

    Parameters
    ----------
    records : list of dict
        Each with ``"ok"`` and ``"values"``.
    columns : sequence of str
        The columns to normalise; lower is better in every one.

    Notes
    -----
    Over the records that succeeded and have a finite value in a column: ``best`` is the
    smallest value and ``largest`` the largest.  ``normalised = value / best`` (1 for the best
    method; where ``best`` is 0 a zero value gives 1 and any other ``inf``);
    ``bars = value / largest`` in ``[0, 1]`` (the paper's bars, each measure scaled on its own).
    """
    for r in records:
        r.setdefault("normalised", {})
        r.setdefault("bars", {})
    for c in columns:
        vals = [r["values"].get(c) for r in records if r["ok"]]
        vals = [float(v) for v in vals if v is not None and math.isfinite(float(v))]
        if not vals:
            continue
        best, top = min(vals), max(vals)
        for r in records:
            v = r["values"].get(c) if r["ok"] else None
            if v is None or not math.isfinite(float(v)):
                continue
            v = float(v)
            if best > 0:
                r["normalised"][c] = v / best
            else:
                r["normalised"][c] = 1.0 if v == best else float("inf")
            r["bars"][c] = v / top if top > 0 else 1.0
    return records


def _methods_bar(methods, show: bool):
    """The methods, one after another, with a tqdm bar on stderr (where ``show``) that
    names the method running."""
    from tqdm import tqdm

    bar = tqdm(methods, desc="methods", unit="method", disable=not show or len(methods) < 2)
    for m in bar:
        bar.set_postfix_str(m)
        yield m


def _parse_methods(text, valid, what):
    names = [m.strip() for m in text.split(",") if m.strip()] if text else list(valid)
    if not names:
        raise MethodError("--methods names no method")
    bad = [m for m in names if m not in valid]
    if bad:
        raise MethodError(f"unknown {what} {', '.join(map(repr, bad))}; valid: {', '.join(valid)}")
    seen = []
    for m in names:
        if m not in seen:
            seen.append(m)
    return seen


def _pair_curves(pair):
    """Curves of ``--pair``: two files or one built-in name; returns P, Q, closed, label."""
    from ..data import pairs

    if len(pair) == 1:
        name = pair[0]
        if name not in BUILTIN_PAIRS:
            raise SliceReconError(f"--pair {name}: not a built-in pair; give two curve files "
                                  f"or one of {', '.join(BUILTIN_PAIRS)}")
        P, Q = getattr(pairs, name)()
        return P, Q, name != "s_strokes", name
    if len(pair) != 2:
        raise SliceReconError(f"--pair takes two curve files A B or one built-in name; got {len(pair)} values")
    from ..io.curve_files import read_curve

    A, ca = read_curve(pair[0])
    B, cb = read_curve(pair[1])
    known = [c for c in (ca, cb) if c is not None]
    closed = None if not known else (known[0] if len(known) == 1 or ca == cb else (ca, cb))
    return A, B, closed, f"{Path(pair[0]).name} -> {Path(pair[1]).name}"


# --------------------------------------------------------------------------------------
# one morph: measures and drawing arrays
# --------------------------------------------------------------------------------------

def _morph_run(P, Q, method, *, closed, spacing, height, names=("P", "Q"), repeats=2):
    """Correspond (timed, the fastest of ``repeats`` runs), then measure; returns (morph,
    seconds, measures)."""
    from ..measure.measures import morph_measures
    from ..morph.morphs import correspond

    # the faster of two runs: the first call of a method may pay for imports and caches
    seconds = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        mo = correspond(P, Q, method=method, closed=closed, names=names)
        seconds = min(seconds, time.perf_counter() - t0)
    return mo, seconds, morph_measures(mo, spacing=spacing, height=height)


def _compat_line(mo) -> str | None:
    comp = getattr(mo, "compatibility", None)
    return comp.summary() if comp is not None else None


def _draw_morph(mo, out: Path, method: str, *, height, frames: int, figures: bool, stem=None):
    """Arrays for the paper figure and, if ``figures``, the three PNGs of one morph."""
    from ..measure.measures import sample_morph, stacked_surface
    from . import report

    F = mo.frames(frames)
    X = sample_morph(mo, side="P", steps=32).X
    panel = {"method": method, "frames": F, "X": X, "P": mo.P, "Q": mo.Q, "closed": mo.closed,
             "surface_png": None}
    files = []
    stem = stem or method
    if figures:
        files.append(report.plot_curves(out / f"{stem}_curves.png", F, mo.P, mo.Q,
                                        closed=mo.closed, title=f"{method}: morph curves"))
        files.append(report.plot_trajectories(out / f"{stem}_trajectories.png", X, mo.P, mo.Q,
                                              closed=mo.closed, title=f"{method}: trajectories"))
        V, Fs, _ = stacked_surface(mo, height=height, frames=17, columns=96)  # only to draw
        png = report.render_surface(out / f"{stem}_surface.png", V, Fs, size=(360, 320))
        panel["surface_png"] = str(png)
        files.append(png)
    return panel, [str(f) for f in files]


# --------------------------------------------------------------------------------------
# a pair of curves
# --------------------------------------------------------------------------------------

def compare_pair(P, Q, methods, *, closed=None, out=None, label="pair", frames: int = 9,
                 figures: bool = True, progress=None, show: bool = False) -> dict:
    """Every 2D morph of ``methods`` on one pair of curves: measures, figures, report files.

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) array_like of float
        Two loops or two strokes with shared end points (mm or any unit).
    methods : list of str
        Names in :data:`slicerecon.morph.morphs.MORPHS`.
    closed : bool, (bool, bool) or None
        As for :func:`slicerecon.morph.morphs.correspond`.
    out : str or Path, optional
        Directory for ``report.json``, ``report.md`` and the PNGs (created).
    label : str
        The input's name in the report.
    frames : int
        In-between curves drawn per method.
    figures : bool
        Draw the PNGs.
    progress : callable, optional
        Called with one line per method.
    show : bool
        A progress bar over the methods on stderr.

    Returns
    -------
    dict
        The report (as written to ``report.json``), with ``"panels"`` (the drawing arrays
        per method, not written).

    Notes
    -----
    Every method is measured at the same sampling: ``u = min(L_P, L_Q) / DEFAULT_SAMPLES``
    from the input curves, and the stacked surface's height is the mean of the two curves'
    diameters (:func:`slicerecon.measure.measures.curve_diameter`).
    """
    from ..contours.curves import as_curve
    from ..measure.measures import DEFAULT_SAMPLES, common_spacing, curve_diameter
    from ..morph.morphs import infer_closed

    P = as_curve(P, name="P")
    Q = as_curve(Q, name="Q")
    cl = closed
    if cl is None:
        _, _, cl = infer_closed(P, Q)
    c0 = cl[0] if isinstance(cl, tuple) else bool(cl)
    spacing = common_spacing(P, Q, closed=c0)
    height = 0.5 * (curve_diameter(P) + curve_diameter(Q))
    outp = _out_dir(out)
    records, panels = [], []
    for m in _methods_bar(methods, show):
        rec, panel = _pair_record(P, Q, m, closed=closed, spacing=spacing, height=height,
                                  outp=outp, frames=frames, figures=figures)
        records.append(rec)
        panels.append(panel)
        if progress:
            progress(f"{m}: " + ("ok" if rec["ok"] else f"failed: {rec['error']}"))
    cols = list(PAIR_COLUMNS)
    norm_cols = [c for c in cols if c not in _NOT_NORMALISED]
    normalise(records, norm_cols)
    report_ = {"input": label, "mode": "pair", "methods": list(methods), "columns": cols,
               "normalised_columns": norm_cols, "records": records,
               "sampling": {"spacing": spacing, "height": height},
               "notes": [f"every morph sampled at u = {spacing:.4g} (min(L_P, L_Q) / {DEFAULT_SAMPLES}); "
                         f"stacked surface height {height:.4g} (mean of the curves' diameters)",
                         "normalised: value / best method's value (lower is better)"]}
    if outp is not None:
        _write_reports(outp, report_, panels, norm_cols, figures, title=label)
    report_["panels"] = panels
    return report_


def _out_dir(out) -> Path | None:
    """``out`` as a Path, made if missing (None stays None)."""
    if out is None:
        return None
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    return outp


def _pair_record(P, Q, method, *, closed, spacing, height, outp, frames, figures):
    """One morph on the pair: its record (measures, time, files) and its drawing panel;
    a failure is recorded, not raised."""
    from ..measure.measures import MEASURES

    rec = {"method": method, "kind": "morph", "ok": False, "error": None, "values": {},
           "files": []}
    try:
        mo, secs, meas = _morph_run(P, Q, method, closed=closed, spacing=spacing, height=height)
        rec.update(ok=True, seconds=secs, measures=meas, compatibility=_compat_line(mo),
                   pairs=len(mo))
        rec["values"] = {k: meas[k] for k in MEASURES}
        rec["values"]["seconds"] = secs
        panel, files = _draw_morph(mo, outp or Path("."), method, height=height, frames=frames,
                                   figures=figures and outp is not None)
        rec["files"] = files
    except Exception as exc:  # a failing method is recorded; the others go on
        rec["error"] = _one_line(exc)
        panel = {"method": method, "error": rec["error"]}
    return rec, panel


# --------------------------------------------------------------------------------------
# a segmented stack
# --------------------------------------------------------------------------------------

def compare_stack(volume, methods, *, label: int = 1, truth=None, out=None,
                  max_pairs: int = DEFAULT_MAX_PAIRS, frames: int = 9, figures: bool = True,
                  progress=None, show: bool = False) -> dict:
    """Every method of ``methods`` on one segmented stack: meshes, checks, measures, figures.

    Parameters
    ----------
    volume : Volume
    methods : list of str
        Names in :data:`slicerecon.reconstruct.METHODS` (3D) and/or
        :data:`slicerecon.morph.morphs.MORPHS` (2D measures over the 1-1 slice pairs).
    label : int
    truth : tuple of ((n, 3), (m, 3)) arrays, optional
        Ground-truth mesh in the input's physical frame.
    out : str or Path, optional
        Directory for the reports, the meshes (``<method>.ply``) and the PNGs.
    max_pairs : int
        At most this many 1-1 pairs (evenly spread over the stack) per 2D morph.
    frames, figures, progress, show
        As for :func:`compare_pair`.

    Returns
    -------
    dict
        The report as written to ``report.json``.  A 3D method's record has ``made_by``,
        the method that made the surface (``mesh.info["method"]``); where that is not the
        method asked for, ``method_requested`` and ``loft_failed`` say which and why.
    """
    from ..morph.morphs import MORPHS
    from ..reconstruct import METHODS

    outp = _out_dir(out)
    has_morph = any(m in MORPHS for m in methods)
    pairs = slice_pairs(volume, label, max_pairs=max_pairs) if has_morph else None
    name = Path(volume.path).name if volume.path else "volume"
    if "mci" in methods and "mci" in METHODS:
        _warm_up_mci()
    records, panels = [], []
    for m in _methods_bar(methods, show):
        rec = _stack_record(volume, m, label=label, truth=truth, pairs=pairs, outp=outp,
                            frames=frames, figures=figures, panels=panels, name=name)
        records.append(rec)
        if progress:
            progress(f"{m}: " + _progress_word(rec))
    cols = _stack_columns(methods, has_morph=has_morph, truth=truth is not None)
    norm_cols = [c for c in cols if c not in _NOT_NORMALISED]
    normalise(records, norm_cols)
    report_ = {"input": name, "mode": "stack", "methods": list(methods), "columns": cols,
               "normalised_columns": norm_cols, "records": records,
               "notes": _stack_notes(volume, name, label, pairs, max_pairs, truth is not None)}
    if outp is not None:
        _write_reports(outp, report_, panels if figures else [], norm_cols, figures, title=name)
    return report_


def slice_pairs(volume, label: int, *, max_pairs: int = DEFAULT_MAX_PAIRS) -> list:
    """The 1-1 contour pairs of consecutive slices, at most ``max_pairs`` evenly chosen.

    Returns
    -------
    list of ((n, 2), (m, 2), int)
        The lower and upper contour (mm) and the lower slice's index.
    """
    from ..contours.slices import stack_contours
    from ..surface.pairing import pair_stack

    stack = stack_contours(volume, label)
    groups = pair_stack(stack)
    pairs = [(stack[k][g.lower[0]].points, stack[k + 1][g.upper[0]].points, k)
             for k, gs in enumerate(groups) for g in gs if g.event == "1-1"]
    if len(pairs) > max_pairs:
        idx = np.unique(np.linspace(0, len(pairs) - 1, max_pairs).round().astype(int))
        pairs = [pairs[i] for i in idx]
    return pairs


def _warm_up_mci() -> None:
    """ITK loads lazily (seconds): warm it up so that mci is timed as the others are."""
    from ..surface.mci import morphological_contour_interpolation

    warm = np.zeros((3, 6, 6), np.uint8)
    warm[:, 2:4, 2:4] = 1
    morphological_contour_interpolation(warm, (2.0, 1.0, 1.0))


def _progress_word(rec: dict) -> str:
    word = f"failed: {rec['error']}" if rec["error"] else "ok"
    if rec.get("method_requested"):
        word += f" ({fallback_note(rec['made_by'], rec['method_requested'], rec['loft_failed'])})"
    return word


def _stack_record(volume, method, *, label, truth, pairs, outp, frames, figures, panels,
                  name) -> dict:
    """One method's record: as a 3D method (mesh, checks, measures, accuracy) and/or as a
    2D morph (measures over the slice pairs); each part's failure is recorded, and the
    record is ``ok`` while it has any value."""
    from ..morph.morphs import MORPHS
    from ..reconstruct import METHODS

    rec = {"method": method, "kind": [], "ok": True, "error": None, "values": {}, "files": []}
    errors = []
    if method in METHODS:
        rec["kind"].append(METHODS[method].kind)
        try:
            _add_mesh(rec, volume, method, label=label, truth=truth, outp=outp,
                      figures=figures, name=name)
        except Exception as exc:
            errors.append(_one_line(exc))
    if method in MORPHS:
        rec["kind"].append("morph")
        try:
            _add_morph(rec, method, pairs, float(volume.spacing[0]), outp, frames, figures,
                       panels)
        except Exception as exc:
            errors.append(_one_line(exc))
    rec["kind"] = "+".join(rec["kind"])
    if errors:
        rec["ok"] = bool(rec["values"])
        rec["error"] = "; ".join(errors)
    return rec


def _add_mesh(rec, volume, method, *, label, truth, outp, figures, name) -> None:
    """Reconstruct by ``method`` and put the mesh's method, checks, measures and files in
    ``rec``."""
    from ..measure.report import mesh_report
    from ..reconstruct import reconstruct

    mesh = reconstruct(volume, label=label, method=method)
    rep = mesh_report(mesh.vertices, mesh.faces, truth=truth)
    rec.update(_made_by(mesh.info))
    rec["seconds"] = mesh.info["seconds"]
    rec["mesh"] = rep
    rec["mesh_ok"] = rep["check"]["ok"]
    rec["problems"] = rep["problems"]
    rec["values"].update(_mesh_values(rep, mesh.info["seconds"]))
    line = _treatment_line(mesh.info)
    if line is not None:
        rec["compatibility"] = line
    if outp is not None:
        rec["files"] += _mesh_files(mesh, method, outp, figures=figures, name=name)


def _made_by(info: dict) -> dict:
    """The record's fields that name the method that made a surface, from its ``info``:
    ``made_by``, and where it is not the method asked for, ``method_requested`` and
    ``loft_failed``."""
    out = {"made_by": info["method"]}
    if "method_requested" in info:
        out.update(method_requested=info["method_requested"],
                   loft_failed=info.get("loft_failed"))
    return out


def _mesh_values(rep: dict, seconds: float) -> dict:
    """The table's mesh columns (and accuracy columns, with a truth) from a mesh report."""
    v = dict(mesh_area=rep["area"], mesh_volume=rep["volume"],
             mesh_mean_sq_H=rep["mean_sq_mean_curvature"],
             mesh_max_sq_H=rep["max_sq_mean_curvature"], seconds=seconds)
    if "accuracy" in rep:
        a = rep["accuracy"]
        v.update(mean_distance=a["mean"], hd95=a["hd95"], hausdorff=a["hausdorff"],
                 abs_volume_error=a["abs_volume_error"])
    return v


def _treatment_line(info: dict) -> str | None:
    """What the loft did, for the report's checks: the method that made the surface where
    the loft fell back, else the loft's groups; None for a volumetric method."""
    from ..surface.loft import BMORPHS

    if "method_requested" in info:
        return fallback_note(info["method"], info["method_requested"], info.get("loft_failed"))
    if "loft_line" not in info:
        return None
    made = info["method"]
    why = "not b-compatible" if made in BMORPHS else f"the {made} morph failed on"
    return (f"groups: {info['loft_line']}; {len(info['not_b_compatible'])} 1-1 pair(s) "
            + why)


def _mesh_files(mesh, method, outp: Path, *, figures: bool, name: str) -> list[str]:
    """``<method>.ply`` and, with ``figures``, ``<method>_surface.png`` (titled by the method
    that made the surface)."""
    from ..io.meshes import write_mesh

    files = [str(write_mesh(mesh.vertices, mesh.faces, outp / f"{method}.ply",
                            space=mesh.info.get("space")))]
    if figures:
        from . import report

        made = mesh.info["method"]
        what = method if made == method else f"{method}, made by {made}"
        files.append(str(report.render_surface(outp / f"{method}_surface.png", mesh.vertices,
                                               mesh.faces, title=f"{what} ({name})")))
    return files


def _add_morph(rec, method, pairs, dz, outp, frames, figures, panels) -> None:
    """Put a morph's measures over the slice pairs (and its files) in ``rec``."""
    from ..measure.measures import MEASURES

    res = _stack_morph(method, pairs, dz, outp, frames, figures, panels)
    rec["files"] += res.pop("files", [])
    line = res.pop("compatibility")
    rec["compatibility"] = "; ".join(x for x in (rec.get("compatibility"), line) if x)
    rec.update(res)
    for k in MEASURES:
        rec["values"][k] = rec["measures"][k]


def _stack_columns(methods, *, has_morph: bool, truth: bool) -> list[str]:
    """The table's columns: the seven measures (with a morph), the mesh columns (with a 3D
    method) and the accuracy columns (with a truth too), then the time."""
    from ..measure.measures import MEASURES
    from ..reconstruct import METHODS

    cols = []
    if has_morph:
        cols += list(MEASURES)
    if any(m in METHODS for m in methods):
        cols += list(MESH_COLUMNS)
        if truth:
            cols += list(ACCURACY_COLUMNS)
    cols.append("seconds")
    return cols


def _stack_notes(volume, name, label, pairs, max_pairs, truth: bool) -> list[str]:
    notes = [f"input {name}, label {label}, spacing (dz, dy, dx) = {tuple(volume.spacing)} mm"]
    if pairs is not None:
        notes.append(f"2D morph measures averaged over {len(pairs)} 1-1 contour pair(s) of "
                     f"consecutive slices (at most {max_pairs}), stacked-surface height "
                     f"dz = {float(volume.spacing[0]):g} mm")
    if truth:
        notes.append("accuracy against the --truth mesh: mean symmetric surface distance, 95 % "
                     "Hausdorff, Hausdorff, |volume error| (slicerecon.measure.accuracy.surface_distance, "
                     "4 samples per mm^2 on each surface, both directions)")
    notes.append("normalised: value / best method's value (lower is better); volume and time "
                 "are not normalised")
    return notes


def _stack_morph(method, pairs, dz, outp, frames, figures, panels):
    """The seven measures of one morph averaged over the slice pairs, and one drawn pair."""
    from ..measure.measures import MEASURES

    if not pairs:
        raise SliceReconError("no 1-1 contour pair between consecutive slices to morph")
    sums = {k: 0.0 for k in MEASURES}
    n_ok, n_compat, n_verdict, fails, secs = 0, 0, 0, [], 0.0
    drawn = None
    mid = len(pairs) // 2
    for i, (P, Q, k) in enumerate(pairs):
        from ..measure.measures import common_spacing

        spacing = common_spacing(P, Q, closed=True)
        try:
            # the first pair warms the method up; the others are timed once
            mo, s, meas = _morph_run(P, Q, method, closed=True, spacing=spacing, height=dz,
                                     names=(f"slice {k}", f"slice {k + 1}"),
                                     repeats=2 if i == 0 else 1)
        except Exception as exc:
            fails.append(f"slices {k}-{k + 1}: {_one_line(exc)}")
            continue
        secs += s
        n_ok += 1
        comp = getattr(mo, "compatibility", None)
        if comp is not None:
            n_verdict += 1
            n_compat += int(bool(comp))
        for key in MEASURES:
            sums[key] += meas[key]
        if drawn is None or i <= mid:
            drawn = (mo, k)
    if not n_ok:
        raise SliceReconError(f"every slice pair failed; first: {fails[0]}")
    out = {"measures": {k: v / n_ok for k, v in sums.items()},
           "pairs": {"used": len(pairs), "measured": n_ok, "with_verdict": n_verdict,
                     "b_compatible": n_compat, "failed": fails[:10], "n_failed": len(fails)},
           "morph_seconds": secs}
    verdict = (f"{n_compat} of {n_verdict} with a verdict b-compatible as morphed here "
               "(contours resampled by correspond's default; the loft judges them as traced, so its "
               "count can differ)" if n_verdict else "no b-compatibility verdict")
    out["compatibility"] = f"{n_ok} of {len(pairs)} slice pair(s) measured, {verdict}"
    if outp is not None and drawn is not None:
        panel, files = _draw_morph(drawn[0], outp, method, height=dz, frames=frames, figures=figures,
                                   stem=f"{method}_pair")
        panel["method"] = f"{method} (slices {drawn[1]}-{drawn[1] + 1})"
        panels.append(panel)
        out["files"] = files
    return out


def _write_reports(outp: Path, report_: dict, panels, norm_cols, figures: bool, *, title: str):
    from . import report

    recs = report_["records"]
    files = []
    if figures:
        ok = [r["method"] for r in recs if r["ok"] and r.get("bars")]
        bars = {r["method"]: r["bars"] for r in recs if r["ok"]}
        cols = [c for c in norm_cols if any(c in b for b in bars.values())]
        if ok and cols:
            files.append(str(report.plot_bars(outp / "bars.png", ok, bars, cols,
                                              title=f"{title}: each measure / its largest value")))
        drawable = [p for p in panels if "frames" in p or p.get("error")]
        if drawable and report_["mode"] == "pair":
            files.append(str(report.paper_figure(outp / "figure.png", drawable, bars=bars,
                                                 bar_columns=cols, title=title)))
        elif drawable:
            files.append(str(report.paper_figure(outp / "figure.png",
                                                 [p for p in drawable if "frames" in p],
                                                 title=f"{title}: one slice pair per morph")))
    report_["files"] = files
    report.write_json(outp / "report.json", jsonable(report_))
    report.write_text(outp / "report.md", report.markdown_report(jsonable(report_)))


# --------------------------------------------------------------------------------------
# the command line
# --------------------------------------------------------------------------------------

def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``compare`` subparser to an ``argparse`` subparsers object and return it."""
    p = subparsers.add_parser(
        "compare", prog="slicerecon compare",
        help="run several methods on one input and compare them (report.json, report.md, PNGs)",
        description="Run several reconstruction methods or 2D morphs on one input and write "
                    "DIR/report.json, DIR/report.md and PNG figures (paper section 6).")
    p.add_argument("input", metavar="INPUT", nargs="?", default=None,
                   help="segmented stack (TIFF, PNG folder, NIfTI, NRRD, MetaImage, .npy, DICOM SEG)")
    p.add_argument("--pair", nargs="+", metavar="A", default=None,
                   help="compare 2D morphs on two curve files A B (.csv, .npy, .svg) or on a "
                        f"built-in pair: {', '.join(BUILTIN_PAIRS)}")
    p.add_argument("--methods", default=None, metavar="a,b,...",
                   help="comma-separated methods (default: every registered one); for a stack "
                        "the reconstruction methods, and 2D morphs measured on its slice pairs")
    p.add_argument("--truth", default=None, metavar="MESH",
                   help="ground-truth mesh (same physical frame) for the accuracy columns")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--label", type=int, default=None, metavar="N",
                   help="label of a stack (default: 1 for a binary mask, else the only label)")
    p.add_argument("--max-pairs", type=int, default=DEFAULT_MAX_PAIRS, metavar="N",
                   help=f"at most N 1-1 slice pairs per 2D morph (default {DEFAULT_MAX_PAIRS})")
    p.add_argument("--no-figures", dest="figures", action="store_false", help="write no PNGs")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run ``slicerecon compare``; return the exit code (0 ok, 2 bad input or options)."""
    try:
        out, truth = _check_args(args)
        if args.pair is not None:
            rep = _run_pair(args, out, truth)
        else:
            rep = _run_stack(args, out, truth)
    except SliceReconError as exc:
        return print_error(exc)
    if not args.quiet:
        bad = [r["method"] for r in rep["records"] if r.get("error")]
        print(f"{out / 'report.md'}: {len(rep['records'])} method(s)"
              + (f", failed: {', '.join(bad)}" if bad else ", all ran"))
    return EXIT_OK


def _say(args):
    """Lines as the methods finish (unless ``--quiet``), printed above the bar."""
    from tqdm import tqdm

    return None if args.quiet else (lambda line: tqdm.write(line, file=sys.stdout))


def _show(args) -> bool:
    from .common import stderr_is_tty

    return not args.quiet and stderr_is_tty()


def _check_args(args):
    """The output folder and the truth mesh (or None), once the options are checked."""
    if (args.input is None) == (args.pair is None):
        raise SliceReconError("give either INPUT (a stack) or --pair A B / --pair NAME")
    if args.max_pairs < 1:
        raise SliceReconError(f"--max-pairs must be at least 1; got {args.max_pairs}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputFileError(f"{out}: exists and is not a directory")
    truth = None
    if args.truth is not None:
        from ..io.meshes import read_mesh

        truth = read_mesh(args.truth)
    if args.pair is not None and truth is not None:
        raise SliceReconError("--truth is for a stack; a curve pair has no ground-truth surface")
    return out, truth


def _run_pair(args, out: Path, truth) -> dict:
    from ..morph.morphs import MORPHS

    methods = _parse_methods(args.methods, list(MORPHS), "morph")
    P, Q, closed, label = _pair_curves(args.pair)
    return compare_pair(P, Q, methods, closed=closed, out=out, label=label,
                        figures=args.figures, progress=_say(args), show=_show(args))


def _run_stack(args, out: Path, truth) -> dict:
    from ..io.volume import read_volume
    from ..morph.morphs import MORPHS
    from ..reconstruct import METHODS

    valid = list(METHODS) + [m for m in MORPHS if m not in METHODS]
    methods = _parse_methods(args.methods, valid, "method")
    volume = read_volume(args.input)
    label = _stack_label([int(v) for v in volume.labels_present()], args.label,
                         Path(args.input).name)
    return compare_stack(volume, methods, label=label, truth=truth, out=out,
                         max_pairs=args.max_pairs, figures=args.figures, progress=_say(args),
                         show=_show(args))


def _stack_label(present, label, src: str) -> int:
    """``--label``, else the only label, else 1."""
    if label is not None:
        return label
    if len(present) == 1:
        return present[0]
    if 1 in present:
        return 1
    raise SliceReconError(f"{src}: holds labels {', '.join(map(str, present[:20]))}; "
                          "choose one with --label N")

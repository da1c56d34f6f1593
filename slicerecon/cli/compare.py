"""``slicerecon compare`` and ``slicerecon measure``: many methods on one input, one mesh measured.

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
recorded with its one-line error and the others go on.

``slicerecon measure MESH [--truth MESH] [--json]`` prints the checks and measures of one mesh
(:func:`slicerecon.measure.report.mesh_report`).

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

__all__ = ["add_compare_parser", "run_compare", "add_measure_parser", "run_measure",
           "compare_pair", "compare_stack", "normalise", "BUILTIN_PAIRS", "PAIR_COLUMNS",
           "MESH_COLUMNS", "ACCURACY_COLUMNS"]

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

def _jsonable(x):
    """Plain JSON values: numpy scalars to Python, non-finite floats to ``None``."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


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
    from ..data import synthetic

    if len(pair) == 1:
        name = pair[0]
        if name not in BUILTIN_PAIRS:
            raise SliceReconError(f"--pair {name}: not a built-in pair; give two curve files "
                                  f"or one of {', '.join(BUILTIN_PAIRS)}")
        P, Q = getattr(synthetic, name)()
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
# the two comparisons
# --------------------------------------------------------------------------------------

def compare_pair(P, Q, methods, *, closed=None, out=None, label="pair", frames: int = 9,
                 figures: bool = True, progress=None) -> dict:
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
    from ..measure.measures import DEFAULT_SAMPLES, MEASURES, curve_diameter
    from ..morph.morphs import infer_closed

    P = as_curve(P, name="P")
    Q = as_curve(Q, name="Q")
    cl = closed
    if cl is None:
        _, _, cl = infer_closed(P, Q)
    c0 = cl[0] if isinstance(cl, tuple) else bool(cl)
    from ..measure.measures import common_spacing

    spacing = common_spacing(P, Q, closed=c0)
    height = 0.5 * (curve_diameter(P) + curve_diameter(Q))
    outp = Path(out) if out is not None else None
    if outp is not None:
        outp.mkdir(parents=True, exist_ok=True)
    records, panels = [], []
    for m in methods:
        rec = {"method": m, "kind": "morph", "ok": False, "error": None, "values": {}, "files": []}
        try:
            mo, secs, meas = _morph_run(P, Q, m, closed=closed, spacing=spacing, height=height)
            rec.update(ok=True, seconds=secs, measures=meas, compatibility=_compat_line(mo),
                       pairs=len(mo))
            rec["values"] = {k: meas[k] for k in MEASURES}
            rec["values"]["seconds"] = secs
            panel, files = _draw_morph(mo, outp or Path("."), m, height=height, frames=frames,
                                       figures=figures and outp is not None)
            rec["files"] = files
            panels.append(panel)
        except Exception as exc:  # a failing method is recorded; the others go on
            rec["error"] = _one_line(exc)
            panels.append({"method": m, "error": rec["error"]})
        records.append(rec)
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


def compare_stack(volume, methods, *, label: int = 1, truth=None, out=None,
                  max_pairs: int = DEFAULT_MAX_PAIRS, frames: int = 9, figures: bool = True,
                  progress=None) -> dict:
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
    frames, figures, progress
        As for :func:`compare_pair`.

    Returns
    -------
    dict
        The report as written to ``report.json``.
    """
    from ..contours.slices import stack_contours
    from ..measure.measures import MEASURES
    from ..measure.report import mesh_report
    from ..morph.morphs import MORPHS
    from ..surface.pairing import pair_stack
    from ..surface.loft import BMORPHS
    from ..reconstruct import METHODS, reconstruct

    outp = Path(out) if out is not None else None
    if outp is not None:
        outp.mkdir(parents=True, exist_ok=True)
    records, panels = [], []
    pairs = None
    has_morph = any(m in MORPHS for m in methods)
    if has_morph:
        stack = stack_contours(volume, label)
        groups = pair_stack(stack)
        pairs = [(stack[k][g.lower[0]].points, stack[k + 1][g.upper[0]].points, k)
                 for k, gs in enumerate(groups) for g in gs if g.event == "1-1"]
        if len(pairs) > max_pairs:
            idx = np.unique(np.linspace(0, len(pairs) - 1, max_pairs).round().astype(int))
            pairs = [pairs[i] for i in idx]
    dz = float(volume.spacing[0])
    name = Path(volume.path).name if volume.path else "volume"
    if "mci" in methods and "mci" in METHODS:
        # ITK loads lazily (seconds): warm it up so that mci is timed as the others are
        from ..surface.mci import morphological_contour_interpolation

        warm = np.zeros((3, 6, 6), np.uint8)
        warm[:, 2:4, 2:4] = 1
        morphological_contour_interpolation(warm, (2.0, 1.0, 1.0))
    for m in methods:
        rec = {"method": m, "kind": [], "ok": True, "error": None, "values": {}, "files": []}
        errors = []
        if m in METHODS:
            rec["kind"].append(METHODS[m].kind)
            try:
                mesh = reconstruct(volume, label=label, method=m)
                rep = mesh_report(mesh.vertices, mesh.faces, truth=truth)
                rec["seconds"] = mesh.info["seconds"]
                rec["mesh"] = rep
                rec["mesh_ok"] = rep["check"]["ok"]
                rec["problems"] = rep["problems"]
                v = rec["values"]
                v.update(mesh_area=rep["area"], mesh_volume=rep["volume"],
                         mesh_mean_sq_H=rep["mean_sq_mean_curvature"],
                         mesh_max_sq_H=rep["max_sq_mean_curvature"], seconds=mesh.info["seconds"])
                if "accuracy" in rep:
                    a = rep["accuracy"]
                    v.update(mean_distance=a["mean"], hd95=a["hd95"], hausdorff=a["hausdorff"],
                             abs_volume_error=a["abs_volume_error"])
                if "loft_line" in mesh.info:
                    why = "not b-compatible" if m in BMORPHS else f"the {m} morph failed on"
                    rec["compatibility"] = (f"groups: {mesh.info['loft_line']}; "
                                            f"{len(mesh.info['not_b_compatible'])} 1-1 pair(s) "
                                            + why)
                if outp is not None:
                    from ..io.meshes import write_mesh

                    rec["files"].append(str(write_mesh(mesh.vertices, mesh.faces, outp / f"{m}.ply")))
                    if figures:
                        from . import report

                        rec["files"].append(str(report.render_surface(
                            outp / f"{m}_surface.png", mesh.vertices, mesh.faces,
                            title=f"{m} ({name})")))
            except Exception as exc:
                errors.append(_one_line(exc))
        if m in MORPHS:
            rec["kind"].append("morph")
            try:
                res = _stack_morph(m, pairs, dz, outp, frames, figures, panels)
                rec["files"] += res.pop("files", [])
                line = res.pop("compatibility")
                rec["compatibility"] = "; ".join(x for x in (rec.get("compatibility"), line) if x)
                rec.update(res)
                for k in MEASURES:
                    rec["values"][k] = rec["measures"][k]
            except Exception as exc:
                errors.append(_one_line(exc))
        rec["kind"] = "+".join(rec["kind"])
        if errors:
            rec["ok"] = bool(rec["values"])
            rec["error"] = "; ".join(errors)
        records.append(rec)
        if progress:
            progress(f"{m}: " + ("ok" if not errors else f"failed: {rec['error']}"))
    cols = []
    if has_morph:
        cols += list(MEASURES)
    if any(m in METHODS for m in methods):
        cols += list(MESH_COLUMNS)
        if truth is not None:
            cols += list(ACCURACY_COLUMNS)
    cols.append("seconds")
    norm_cols = [c for c in cols if c not in _NOT_NORMALISED]
    normalise(records, norm_cols)
    notes = [f"input {name}, label {label}, spacing (dz, dy, dx) = {tuple(volume.spacing)} mm"]
    if has_morph:
        notes.append(f"2D morph measures averaged over {len(pairs)} 1-1 contour pair(s) of "
                     f"consecutive slices (at most {max_pairs}), stacked-surface height dz = {dz:g} mm")
    if truth is not None:
        notes.append("accuracy against the --truth mesh: mean symmetric surface distance, 95 % "
                     "Hausdorff, Hausdorff, |volume error| (slicerecon.measure.accuracy.surface_distance, "
                     "4 samples per mm^2 on each surface, both directions)")
    notes.append("normalised: value / best method's value (lower is better); volume and time "
                 "are not normalised")
    report_ = {"input": name, "mode": "stack", "methods": list(methods), "columns": cols,
               "normalised_columns": norm_cols, "records": records, "notes": notes}
    if outp is not None:
        _write_reports(outp, report_, panels if figures else [], norm_cols, figures, title=name)
    return report_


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
    report.write_json(outp / "report.json", _jsonable(report_))
    report.write_text(outp / "report.md", report.markdown_report(_jsonable(report_)))


# --------------------------------------------------------------------------------------
# the command line
# --------------------------------------------------------------------------------------

def add_compare_parser(subparsers) -> argparse.ArgumentParser:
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
    p.set_defaults(func=run_compare)
    return p


def run_compare(args) -> int:
    """Run ``slicerecon compare``; return the exit code (0 ok, 2 bad input or options)."""
    try:
        return _run_compare(args)
    except SliceReconError as exc:
        print(f"slicerecon: error: {exc}", file=sys.stderr)
        return 2


def _say(args):
    return None if args.quiet else (lambda line: print(line, flush=True))


def _run_compare(args) -> int:
    from ..morph.morphs import MORPHS
    from ..reconstruct import METHODS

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
    if args.pair is not None:
        if truth is not None:
            raise SliceReconError("--truth is for a stack; a curve pair has no ground-truth surface")
        methods = _parse_methods(args.methods, list(MORPHS), "morph")
        P, Q, closed, label = _pair_curves(args.pair)
        rep = compare_pair(P, Q, methods, closed=closed, out=out, label=label,
                           figures=args.figures, progress=_say(args))
    else:
        from ..io.volume import read_volume

        valid = list(METHODS) + [m for m in MORPHS if m not in METHODS]
        methods = _parse_methods(args.methods, valid, "method")
        volume = read_volume(args.input)
        present = [int(v) for v in volume.labels_present()]
        if args.label is not None:
            label = args.label
        elif len(present) == 1 or 1 in present:
            label = present[0] if len(present) == 1 else 1
        else:
            raise SliceReconError(f"{Path(args.input).name}: holds labels "
                                  f"{', '.join(map(str, present[:20]))}; choose one with --label N")
        rep = compare_stack(volume, methods, label=label, truth=truth, out=out,
                            max_pairs=args.max_pairs, figures=args.figures, progress=_say(args))
    if not args.quiet:
        bad = [r["method"] for r in rep["records"] if r.get("error")]
        print(f"{out / 'report.md'}: {len(rep['records'])} method(s)"
              + (f", failed: {', '.join(bad)}" if bad else ", all ran"))
    return 0


def add_measure_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``measure`` subparser to an ``argparse`` subparsers object and return it."""
    p = subparsers.add_parser(
        "measure", prog="slicerecon measure", help="checks and measures of one mesh",
        description="Print the checks (watertight, manifold, oriented, self-intersections, "
                    "Euler number) and measures (area, volume, mean and max squared mean "
                    "curvature with libigl and pymeshlab, triangle corner angles) of a mesh, "
                    "and with --truth its accuracy (mean symmetric distance, HD95, Hausdorff, "
                    "volume error).")
    p.add_argument("mesh", metavar="MESH", help="mesh file (.ply .stl .obj .off .vtp .vtk)")
    p.add_argument("--truth", default=None, metavar="MESH", help="ground-truth mesh, same frame")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_measure)
    return p


def run_measure(args) -> int:
    """Run ``slicerecon measure``; return the exit code (0 ok, 2 bad input)."""
    import json

    from ..io.meshes import read_mesh
    from ..measure.report import mesh_report

    try:
        V, F = read_mesh(args.mesh)
        truth = read_mesh(args.truth) if args.truth is not None else None
        rep = _jsonable(mesh_report(V, F, truth=truth))
    except SliceReconError as exc:
        print(f"slicerecon: error: {exc}", file=sys.stderr)
        return 2
    rep = {"mesh": str(args.mesh), **rep}
    if args.json:
        print(json.dumps(rep, indent=2))
        return 0
    print(_measure_text(rep))
    return 0


def _measure_text(rep: dict) -> str:
    from .report import format_value as f

    c = rep["check"]
    lines = [
        f"{rep['mesh']}: {c['n_vertices']} vertices, {c['n_faces']} faces, "
        f"{c['n_components']} component(s)",
        f"  area            {f(rep['area'])} mm^2 (numpy), {f(rep['area_meshlab'])} mm^2 (pymeshlab)",
        f"  volume          {f(rep['volume'])} mm^3 (numpy), {f(rep['volume_meshlab'])} mm^3 (pymeshlab)",
        f"  mean H^2        {f(rep['mean_sq_mean_curvature'])} 1/mm^2 (libigl), "
        f"{f(rep['mean_sq_mean_curvature_meshlab'])} 1/mm^2 (pymeshlab)",
        f"  max H^2         {f(rep['max_sq_mean_curvature'])} 1/mm^2 (libigl), "
        f"{f(rep['max_sq_mean_curvature_meshlab'])} 1/mm^2 (pymeshlab)",
        f"  Euler number    {c['euler_characteristic']}, genus {f(c['genus'])}",
        f"  watertight      {f(c['watertight'])}",
        f"  manifold        {f(c['edge_manifold'] and c['vertex_manifold'])} (edges "
        f"{f(c['edge_manifold'])}, vertices "
        f"{f(c['vertex_manifold'])})",
        f"  oriented        {f(c['oriented'])}, outward {f(c['outward'])}",
        f"  self-intersections {f(c['n_self_intersecting_faces'])} face(s)",
        f"  degenerate      {c['n_degenerate_faces']} face(s), {c['n_duplicate_faces']} duplicate(s), "
        f"{c['n_unreferenced_vertices']} unreferenced vertex(es)",
    ]
    if rep.get("angle_max") is not None:
        from ..mesh.geometry import SLIVER_DEG

        lines.append(f"  triangles       corner angles {rep['angle_min']:.1f} to "
                     f"{rep['angle_max']:.1f} deg, {rep['n_sliver_faces']} face(s) with one "
                     f"over {SLIVER_DEG:g} deg")
    lines.append("  verdict         " + ("passes every check" if c["ok"] else "; ".join(rep["problems"])))
    if "accuracy" in rep:
        a = rep["accuracy"]
        lines += [
            "  accuracy against the truth (both directions, "
            f"{f(a['density_used'])} and {f(a['density_used_true'])} samples/mm^2):",
            f"    mean symmetric distance {f(a['mean'])} mm",
            f"    HD95                    {f(a['hd95'])} mm",
            f"    Hausdorff               {f(a['hausdorff'])} mm",
            f"    volume error            {f(a['volume_error'])} mm^3 "
            f"({f(None if a['rel_volume_error'] is None else 100 * a['rel_volume_error'])} %)",
        ]
    return "\n".join(lines)

"""Reproduce section 6 of the b-morph paper: figures 11-13 and their measure tables.

Runs every registered 2D morph (:data:`slicerecon.morph.morphs.MORPHS`: the b-morphs and the
baselines) on the paper's three test cases, the offset circles (figure 11), the S-shaped
strokes (figure 12) and the apple and pear (figure 13), with the seven measures of section 5
(:mod:`slicerecon.measure.measures`) at one sampling for every method, and writes

* ``docs/img/fig11.png``, ``fig12.png``, ``fig13.png``: per method the morph curves (top),
  the trajectories (middle) and the stacked surface (bottom), and the measures as bars, each
  scaled by its largest value (the paper's bar charts);
* ``docs/paper_section6.md``: the tables (values, and normalised to the best method) and a
  check of the paper's two findings: the linear b-morph has the shortest travel distance and
  the circular b-morph the least distortion;
* ``docs/paper_section6.json``: the records.

Usage::

    python pipelines/paper_section6.py [--out docs]
"""

from __future__ import annotations

import argparse
import datetime
import json
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _bench import git_revision  # noqa: E402  (pipelines/ is on sys.path: see _bench.py)

from slicerecon.data import pairs  # noqa: E402
from slicerecon.cli.compare import compare_pair  # noqa: E402
from slicerecon.cli.report import jsonable  # noqa: E402
from slicerecon.measure.measures import (DEFAULT_SAMPLES, DEFAULT_STEPS, DEFAULT_SURFACE_FRAMES,  # noqa: E402
                                 DEFAULT_SURFACE_SAMPLES, MEASURES)
from slicerecon.morph.morphs import MORPHS  # noqa: E402
from slicerecon.cli.report import COLUMNS, format_value, normalised_table, values_table  # noqa: E402

CASES = (
    ("fig11", "offset_circles", "Figure 11: offset circles (radius 10 mm, centres 6 mm apart)"),
    ("fig12", "s_strokes", "Figure 12: mirror S-shaped strokes (length 20 mm, amplitude 2.5 mm)"),
    ("fig13", "apple_pear", "Figure 13: apple and pear (equal areas, overlapping)"),
)

#: The four morphs the paper shows in figure 13.
FIG13_FOUR = ("linear", "circular", "hp", "lb")


def _argmin(records, key, among=None):
    cand = [r for r in records if r["ok"] and r["values"].get(key) is not None
            and (among is None or r["method"] in among)]
    return min(cand, key=lambda r: r["values"][key]) if cand else None


def _finding(records, key, claim, among=None):
    best = _argmin(records, key, among)
    mine = next((r for r in records if r["method"] == claim and r["ok"]), None)
    if best is None or mine is None:
        return f"cannot check: {claim} did not run"
    v = mine["values"][key]
    if best["method"] == claim or best["values"][key] == v:
        others = sorted((r["values"][key], r["method"]) for r in records
                        if r["ok"] and r["method"] != claim and (among is None or r["method"] in among))
        if not others:
            return f"**holds** trivially: {claim} is the only method"
        second, who = others[0]
        ratio = second / v if v else float("inf")
        if ratio < 1.001:
            return (f"**holds, tied**: {claim} {format_value(v)}, {who} {format_value(second)} "
                    f"(within 0.1 %)")
        return (f"**holds**: {claim} has the least {COLUMNS[key][0]} ({format_value(v)}; the next "
                f"best, {who}, has {format_value(second)}, {format_value(ratio)} times)")
    ties = abs(best["values"][key] - v) <= 1e-3 * abs(v)
    return (f"**{'holds within 0.1 % (a tie)' if ties else 'does not hold'}**: {best['method']} "
            f"has the least {COLUMNS[key][0]} ({format_value(best['values'][key])}); {claim} has "
            f"{format_value(v)} ({format_value(v / best['values'][key] if best['values'][key] else float('inf'))} times the best)")


def _ratio_line(results, key, a, b) -> str:
    """``b``'s ``key`` over ``a``'s on each case, with the two values:
    ``fig11 1.012 (3.86 / 3.82), fig12 ...``."""
    out = []
    for fig, _, _ in CASES:
        vals = {r["method"]: r["values"].get(key) for r in results[fig]["records"] if r["ok"]}
        if vals.get(a) and vals.get(b) is not None:
            out.append(f"{fig} {vals[b] / vals[a]:.3f} ({format_value(vals[b])} / "
                       f"{format_value(vals[a])})")
    return ", ".join(out) or "not measured (a method failed)"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs"), help="docs directory (default: docs/)")
    args = ap.parse_args(argv)
    git_revision()  # the code that runs, before this run writes anything
    docs = Path(args.out)
    img = docs / "img"
    img.mkdir(parents=True, exist_ok=True)
    methods = list(MORPHS)
    started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    revision = git_revision()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for fig, case, title in CASES:
            P, Q = getattr(pairs, case)()
            rep = compare_pair(P, Q, methods, out=Path(tmp) / fig, label=title,
                               progress=lambda line, f=fig: print(f"{f}: {line}", flush=True))
            shutil.copyfile(Path(tmp) / fig / "figure.png", img / f"{fig}.png")
            rep.pop("panels")
            results[fig] = rep
            print(f"{fig}: wrote {img / (fig + '.png')}", flush=True)

    lines = ["# Section 6 of the b-morph paper, reproduced", "",
             f"Made by `python pipelines/paper_section6.py` at revision {revision}, {started}.",
             f"Methods: every registered 2D morph ({', '.join(methods)}).", "",
             "All seven measures are computed by `slicerecon.measure.measures` with the two-way sampling of "
             "section 5.1 (uniform samples of P and of Q at the same geodesic spacing "
             f"u = min(L_P, L_Q) / {DEFAULT_SAMPLES}, correspondence interpolated along each curve "
             f"by arc length between the morph's pairs, weights w_i, mean of both ways), "
             f"{DEFAULT_STEPS} time steps, and the stacked surface of section 5.3 at a height equal "
             f"to the mean of the curves' diameters ({DEFAULT_SURFACE_SAMPLES} columns per curve, "
             f"{DEFAULT_SURFACE_FRAMES} frames; libigl curvature, boundary vertices excluded). "
             "Every choice is documented in `slicerecon/measures.py`. Lower is better in every "
             "measure; the normalised tables divide by the best method's value; the bars in the "
             "figures divide by the largest. Times are the faster of two runs of the correspondence "
             "alone.", ""]
    summary = []
    for fig, case, title in CASES:
        rep = results[fig]
        recs = rep["records"]
        lines += [f"## {title}", "", f"![{fig}](img/{fig}.png)", "",
                  f"Sampling: u = {rep['sampling']['spacing']:.4g} mm, surface height "
                  f"{rep['sampling']['height']:.4g} mm.", ""]
        lines += values_table(recs, list(MEASURES) + ["seconds"]) + [""]
        lines += ["Normalised to the best method:", ""]
        lines += normalised_table(recs, list(MEASURES)) + [""]
        comp = [f"{r['method']}: {r['compatibility']}" for r in recs if r["ok"] and r.get("compatibility")]
        if comp:
            lines += ["b-compatibility verdicts: " + "; ".join(comp) + ".", ""]
        f1 = _finding(recs, "travel", "linear")
        f2 = _finding(recs, "distortion", "circular")
        paper_set = [m for m in methods if m != "cp"]
        h1 = _finding(recs, "travel", "linear", paper_set)
        h2 = _finding(recs, "distortion", "circular", paper_set)
        lines += ["Findings among all registered methods:", "",
                  f"- the linear b-morph has the shortest travel distance: {f1}",
                  f"- the circular b-morph has the least distortion: {f2}", "",
                  "Among the methods the paper compared (all but CP, which it leaves out):", "",
                  f"- shortest travel: {h1}", f"- least distortion: {h2}", ""]
        summary.append((fig, f1, f2, h1, h2))
        if fig == "fig13":
            g1 = _finding(recs, "travel", "linear", FIG13_FOUR)
            g2 = _finding(recs, "distortion", "circular", FIG13_FOUR)
            lines += ["Among the paper's four for figure 13 (linear, circular, HP, LB):", "",
                      f"- shortest travel: {g1}", f"- least distortion: {g2}", ""]
            for k in ("acceleration", "stretch", "mean_sq_curvature", "max_sq_curvature"):
                b = _argmin(recs, k, FIG13_FOUR)
                if b:
                    lines.append(f"- least {COLUMNS[k][0]} of the four: {b['method']}")
            lines.append("")
    lines += ["## Summary of the two findings", ""]
    for fig, f1, f2, h1, h2 in summary:
        lines += [f"- {fig}, all methods: shortest travel: {f1}",
                  f"- {fig}, all methods: least distortion: {f2}",
                  f"- {fig}, without CP: shortest travel: {h1}",
                  f"- {fig}, without CP: least distortion: {h2}"]
    lines += ["", "## Notes", "",
              "- CP (closest projection) maps every sample of one curve to its nearest point on "
              "the other, so it can leave part of the other curve unreached (its verdict on figure "
              "13 says where: not onto Q): its short travel there is that of a map that is not a "
              "correspondence of the whole curves. The paper leaves CP out of section 6 for this "
              "reason; the findings are checked with and without it.",
              "- Where the b-morphs are compared with each other the margins are small in "
              "absolute terms: the circular and parabolic paths are both orthogonal to the curves "
              "at their ends (parabolic over circular distortion: "
              f"{_ratio_line(results, 'distortion', 'circular', 'parabolic')}), and HP's travel "
              "over the linear b-morph's is "
              f"{_ratio_line(results, 'travel', 'linear', 'hp')}.",
              "- The S-strokes here are exact mirror images across the line through their end "
              "points, so a uniform arc-length correspondence (LI, CI, LB) pairs the same points as "
              "the ball-map: LI equals the linear b-morph on this case, and the extreme distortion "
              "the paper reports for the uniform-parameterisation morphs on its (not exactly "
              "mirrored) S-curves does not appear.",
              "- The acceleration measure is a first difference across neighbouring samples "
              "(see `slicerecon.measure.measures.acceleration`): it depends on the sampling, which is the "
              "same for every method here, and steps next to a crossing of P and Q are skipped.",
              "- Maximal squared mean curvature is a per-vertex extreme of a discrete surface; "
              "treat differences below about 20 % as noise.",
              ""]
    (docs / "paper_section6.md").write_text("\n".join(lines))
    (docs / "paper_section6.json").write_text(json.dumps(jsonable(
        {"revision": revision, "made": started, "methods": methods, "cases": results}), indent=1) + "\n")
    print(f"wrote {docs / 'paper_section6.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

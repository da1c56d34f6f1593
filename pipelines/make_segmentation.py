"""Write the synthetic 3D Slicer segmentation of ``data_synthetic/segmentation/``.

``python pipelines/make_segmentation.py`` writes ``kidney.seg.nrrd``: three analytic
shapes sampled on one grid (4 mm slices, 1 mm pixels, a voxel inside iff its centre is)
and written as 3D Slicer 5 writes a segmentation whose segments overlap
(:func:`slicerecon.data.stacks.write_slicer_segmentation`): layer 0 holds the kidney
(value 1) and the cyst (value 2), layer 1 the tumour (value 1), which overlaps the
kidney.  Deterministic; the exact volumes are printed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from slicerecon.data.shapes import ellipsoid, sphere
from slicerecon.data.stacks import make_stack, write_slicer_segmentation

SPACING = (4.0, 1.0, 1.0)
ORIGIN = (-40.0, -30.0, -24.0)
SIZE = (13, 61, 81)

#: name, shape, layer, value, colour (Slicer's 0-1 RGB)
SEGMENTS = [
    ("kidney", ellipsoid(semi_axes=(26.0, 15.0, 18.0), angles_deg=(0.0, 0.0, 20.0),
                         center=(-6.0, 0.0, 0.0)), 0, 1, (0.85, 0.45, 0.35)),
    ("tumour", sphere(radius=11.0, center=(14.0, 6.0, 2.0)), 1, 1, (0.95, 0.85, 0.25)),
    ("cyst", sphere(radius=7.0, center=(28.0, -18.0, -6.0)), 0, 2, (0.3, 0.55, 0.9)),
]


def build(out: Path) -> Path:
    layers = np.zeros((2, *SIZE), np.uint8)
    for name, shape, layer, value, _ in SEGMENTS:
        mask, _geo = make_stack(shape, spacing=SPACING, origin=ORIGIN, size=SIZE)
        if np.any(layers[layer][mask > 0]):
            raise SystemExit(f"{name} overlaps a segment of its own layer")
        layers[layer][mask > 0] = value
    out.mkdir(parents=True, exist_ok=True)
    segs = [{"name": n, "value": v, "layer": lay, "color": c} for n, _, lay, v, c in SEGMENTS]
    return write_slicer_segmentation(out / "kidney.seg.nrrd", layers, segs, SPACING, ORIGIN)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="data_synthetic/segmentation")
    args = ap.parse_args(argv)
    path = build(Path(args.out))
    for name, shape, *_ in SEGMENTS:
        print(f"{name}: volume {shape.volume:.2f} mm^3, area {shape.area:.2f} mm^2")
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

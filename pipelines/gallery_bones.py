"""The gallery's bone picture and table: three VHF bones from 4 mm mask stacks, lofted.

Each bone (``../shared/data_real/vhf_meshes/``; CC BY 4.0, Andreassen et al., Sci Data 2022)
is sliced into a mask stack at 0.5 mm pixels and 4 mm slices (as the accuracy benchmark
does), reconstructed with the default method, checked and scored against the STL; the
picture shows the truth (top) and the loft (bottom), and the table is printed as Markdown
for ``docs/gallery.md``.

    python pipelines/gallery_bones.py        # writes docs/img/gallery_bones.png, prints the table
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_accuracy import BONES, load_case  # noqa: E402

from slicerecon.mesh.checks import check_mesh
from slicerecon.measure.accuracy import surface_distance  # noqa: E402
from slicerecon.reconstruct import reconstruct  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DZ = 4.0


def main() -> int:
    import pyvista as pv

    rows, panels = [], []
    for name in BONES:
        vol, Vt, Ft, _ = load_case(name, DZ)
        mesh = reconstruct(vol, label=1)
        c = check_mesh(mesh.vertices, mesh.faces)
        d = surface_distance(mesh.vertices, mesh.faces, Vt, Ft, density=4.0, seed=0)
        with_bone = int(np.count_nonzero(vol.labels.reshape(len(vol.labels), -1).any(axis=1)))
        rows.append(f"| {name} | {' x '.join(map(str, vol.labels.shape))} | {with_bone} | "
                    f"{mesh.info.get('loft_line', mesh.info['method'])} | {d['mean']:.3f} | "
                    f"{d['hd95']:.3f} | {d['hausdorff']:.2f} | "
                    f"{100 * d['rel_volume_error']:+.1f} % | {'ok' if c.ok else '; '.join(c.problems())} |")
        panels.append((name, (Vt, Ft), (mesh.vertices, mesh.faces)))
    pl = pv.Plotter(shape=(2, len(panels)), off_screen=True, window_size=(420 * len(panels), 760))
    for j, (name, truth, loft) in enumerate(panels):
        for i, (V, F, what) in enumerate(((*truth, "truth"), (*loft, "circular, 4 mm"))):
            pl.subplot(i, j)
            faces = np.column_stack([np.full(len(F), 3), F]).ravel()
            pl.add_mesh(pv.PolyData(np.asarray(V, float), faces), color="#e9dcc0",
                        smooth_shading=True, ambient=0.3)
            pl.add_text(f"{name}: {what}", font_size=9)
            pl.camera_position = "xz"
            pl.camera.azimuth = 35
            pl.camera.elevation = 15
            pl.reset_camera()
    out = ROOT / "docs" / "img" / "gallery_bones.png"
    pl.screenshot(str(out))
    print("| bone | stack (Z, Y, X) | slices with bone | treatments | mean distance mm | HD95 mm "
          "| Hausdorff mm | volume error | check |")
    print("|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

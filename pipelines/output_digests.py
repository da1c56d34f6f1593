"""Digests of every method's output, to show that a change leaves the surfaces bit for bit.

Every reconstruction method (``slicerecon methods``) is run on the named synthetic shapes
(``slicerecon.data.shapes.SHAPES``) sampled at 1 mm pixels and 2, 4 and 8 mm slices, and on
labels 2, 3, 6 and 15 of the VTK frog tissue map (``../shared/data_real/frogtissue``, skipped
when absent). For each surface the SHA-256 of its vertex and face arrays (as written:
float64 ``(V, 3)`` little-endian, int64 ``(F, 3)``) is recorded, together with the method
that made it. The main job (``slicerecon data_synthetic/sphere_dz4.tif -o surface.EXT``) is
run through the CLI for each output format and the written file's bytes are hashed too.

``--write FILE`` saves the digests as JSON; ``--compare FILE`` runs again and lists every
surface whose digest differs (exit code 1 when any does). Not a test: it takes minutes.

Usage::

    python pipelines/output_digests.py --write /tmp/before.json [--workers 2]
    python pipelines/output_digests.py --compare /tmp/before.json [--workers 2]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
try:
    import slicerecon  # noqa: F401
except ModuleNotFoundError:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

FROG = ROOT.parent / "shared" / "data_real" / "frogtissue" / "frogtissue.mhd"  # beside the checkout
FROG_LABELS = (2, 3, 6, 15)
SLICE_SPACINGS = (2.0, 4.0, 8.0)
FORMATS = (".ply", ".stl", ".obj", ".vtp", ".vtk")


def _methods() -> list[str]:
    from slicerecon import reconstruct as R

    return list(R.METHODS)


def _digest(V, F) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(V, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(F, dtype="<i8").tobytes())
    return h.hexdigest()


def _synthetic_case(name: str, dz: float):
    from slicerecon.data.stacks import make_stack
    from slicerecon.io.volume import Volume

    labels, geo = make_stack(name, spacing=(dz, 1.0, 1.0))
    return Volume.from_array(labels, spacing=geo.spacing, origin=geo.origin), 1


_FROG_VOLUME = None


def _frog_case(label: int):
    global _FROG_VOLUME
    from slicerecon.io.volume import read_volume

    if _FROG_VOLUME is None:
        _FROG_VOLUME = read_volume(FROG)
    return _FROG_VOLUME, label


def _run(case: tuple) -> tuple[str, dict]:
    """One (kind, key, method) case -> (name, {"digest", "method", "faces"} or {"error"})."""
    from slicerecon import reconstruct as R

    kind, key, method = case
    if kind == "synthetic":
        vol, label = _synthetic_case(*key)
        name = f"{key[0]}_dz{key[1]:g}/{method}"
    else:
        vol, label = _frog_case(key)
        name = f"frog_{key}/{method}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            mesh = R.reconstruct(vol, label=label, method=method)
        except Exception as exc:  # recorded: an error must stay the same error
            return name, {"error": f"{type(exc).__name__}: {exc}"}
    return name, {"digest": _digest(mesh.vertices, mesh.faces),
                  "method": mesh.info.get("method"), "faces": int(len(mesh.faces))}


def _cli_digests() -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for ext in FORMATS:
            path = Path(tmp) / f"surface{ext}"
            subprocess.run([sys.executable, "-m", "slicerecon", str(ROOT / "data_synthetic" / "sphere_dz4.tif"),
                            "-o", str(path), "--quiet"], check=True, cwd=tmp)
            out[f"cli/sphere_dz4{ext}"] = {"digest": hashlib.sha256(path.read_bytes()).hexdigest()}
    return out


def digests(*, workers: int = 1, frog: bool = True) -> dict:
    """Every case's digest, by name (see the module docstring)."""
    from slicerecon.data.shapes import SHAPES

    methods = _methods()
    cases = [("synthetic", (name, dz), m) for name in SHAPES for dz in SLICE_SPACINGS for m in methods]
    if frog and FROG.exists():
        cases += [("frog", lab, m) for lab in FROG_LABELS for m in methods]
    result = {}
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            for name, row in ex.map(_run, cases, chunksize=4):
                result[name] = row
    else:
        for case in cases:
            name, row = _run(case)
            result[name] = row
    result.update(_cli_digests())
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path, help="save the digests here (JSON)")
    g.add_argument("--compare", type=Path, help="compare against digests saved before")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--no-frog", action="store_true", help="synthetic shapes and the CLI only")
    args = ap.parse_args(argv)
    now = digests(workers=args.workers, frog=not args.no_frog)
    if args.write:
        args.write.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"{len(now)} digests written to {args.write}")
        return 0
    before = json.loads(args.compare.read_text())
    def surface(row):  # what was made, not what it is called
        return None if row is None else {k: v for k, v in row.items() if k != "method"}

    keys = sorted(set(before) | set(now))
    if args.no_frog:  # what was not run is not compared
        keys = [k for k in keys if not k.startswith("frog_")]
    changed = [k for k in keys if surface(before.get(k)) != surface(now.get(k))]
    renamed = [k for k in keys if k not in changed
               and (before.get(k) or {}).get("method") != (now.get(k) or {}).get("method")]
    for k in changed:
        print(f"differs: {k}: {before.get(k)} -> {now.get(k)}")
    for k in renamed:
        print(f"same surface, method named {before[k].get('method')!r} -> {now[k].get('method')!r}: {k}")
    print(f"{len(now)} surfaces, {len(changed)} differ from {args.compare}, "
          f"{len(renamed)} name another method")
    return 1 if changed else 0


if __name__ == "__main__":
    raise SystemExit(main())

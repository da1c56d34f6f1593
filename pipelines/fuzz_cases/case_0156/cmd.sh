#!/bin/sh
# rerun from this folder
cd "$(dirname "$0")"
python -m slicerecon stack.npy -o mesh.ply --method li --cap flat --all-labels --spacing 1.85937 0.590364 1.03183 --quiet

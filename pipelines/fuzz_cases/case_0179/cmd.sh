#!/bin/sh
# rerun from this folder
cd "$(dirname "$0")"
python -m slicerecon stack.nrrd -o mesh.ply --method li --cap none --label 1 --quiet

#!/bin/sh
# rerun from this folder
cd "$(dirname "$0")"
python -m slicerecon stack.nrrd -o mesh.ply --method linear --cap flat --label 1 --quiet

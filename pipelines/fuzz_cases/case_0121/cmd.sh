#!/bin/sh
# rerun from this folder
cd "$(dirname "$0")"
python -m slicerecon stack.mha -o mesh.ply --method li --cap smooth --label 1 --quiet

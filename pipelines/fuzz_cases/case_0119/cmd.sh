#!/bin/sh
# rerun from this folder
cd "$(dirname "$0")"
python -m slicerecon stack.mha -o mesh.ply --method parabolic --cap none --label 1 --quiet

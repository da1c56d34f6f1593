#!/bin/sh
# rerun from this folder
cd "$(dirname "$0")"
python -m slicerecon stack.npy -o mesh.ply --method ci --cap flat --label 1

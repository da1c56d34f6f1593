#!/bin/sh
# rerun from this folder
cd "$(dirname "$0")"
python -m slicerecon stack.npy -o mesh.ply --method linear --cap none --label 1 --spacing 1.9276 1.86438 1.86438 --quiet

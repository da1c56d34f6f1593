#!/bin/sh
# rerun from this folder
cd "$(dirname "$0")"
python -m slicerecon stack.npy -o mesh.ply --method linear --cap none --label 2 --spacing 4.91972 0.349374 0.349374

#!/bin/sh
# rerun from this folder
cd "$(dirname "$0")"
python -m slicerecon stack.tif -o mesh.ply --method circular --cap none --label 1 --spacing 2.59022 1.57744 1.57744

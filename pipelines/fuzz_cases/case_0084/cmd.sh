#!/bin/sh
# rerun from this folder
cd "$(dirname "$0")"
python -m slicerecon stack.nii -o mesh.ply --method linear --cap none --label 1

#!/bin/sh
# rerun from this folder
cd "$(dirname "$0")"
python -m slicerecon stack.nii.gz -o mesh.ply --method hp --cap flat --label 1

#!/bin/sh
# rerun from this folder
cd "$(dirname "$0")"
python -m slicerecon stack.tif -o mesh.ply --method li --cap none --all-labels --spacing 2.40557 1.88159 1.88159 --quiet

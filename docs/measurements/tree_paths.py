"""What the main job's training tree demonstrates: its most-rotated gait paths (the ones the
``rxr_tree`` source and IPT take first), each with its edges, the rotation about +z it
reaches, how much of it the first five edges make, the fewest fingertips on the cube along
it, and how far its last node's setpoints lie from the root's (mean |offset| per joint, rad).
A periodic gait would come back near its start setpoints; a twist and shuffle drifts away.

python docs/measurements/tree_paths.py [PATHS]
"""

from __future__ import annotations

import sys

import numpy as np
from common import parts, training_source

count = int(sys.argv[1]) if len(sys.argv) > 1 else 5
_, sim = parts()
grown = training_source(sim).trees[0]
tree, paths = grown.result.tree, grown.paths.paths
print(f"tree {grown.result.key}: {len(tree)} nodes, {len(paths)} gait paths")
for path in paths[:count]:
    rotation = tree.rotation_z[path]
    offset = np.abs(tree.target[path] - tree.target[path[0]]).mean(axis=1)
    print(
        f"  node {path[-1]}: {len(path) - 1} edges, {rotation[-1]:+.2f} rad "
        f"({rotation[min(5, len(path) - 1)]:+.2f} after five edges), fingertips >= "
        f"{tree.tips[path].min()}, setpoint offset from the root {offset[-1]:.2f} rad at the "
        f"end (largest {offset.max():.2f})"
    )

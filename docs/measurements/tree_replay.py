"""Whether the main job's training tree holds a gait that can be repeated: its best "cycle"
(the ancestor-to-descendant segment that turns the cube most while its setpoints end within
``CYCLE_OFFSET`` rad per joint of where they began) replayed from the segment's first state
with the simulator's own step, its setpoints taken relative to the segment's start so that
each repetition starts where the last one ended:

- exactly as the tree made it (one control step per edge, the setpoints jumping as its
  actions did), repeated;
- each waypoint held for two control steps;
- at the policy's limit, each step's setpoint change clipped to ``ACTION_SCALE`` (what one
  full action moves), one and three steps per waypoint.

It also prints how many of the tree's path edges move some joint's setpoint by more than
``ACTION_SCALE``: a policy cannot take them in one step. With ALPHA, the same for a tree of
the main job's size grown with that action noise std instead of the paper's 0.15 rad
(``rxr-bench tree --object cube --alpha ALPHA`` grows and caches it).

python docs/measurements/tree_replay.py [ALPHA]
"""

from __future__ import annotations

import itertools
import sys

import numpy as np
from common import parts, training_source

from rxr_bench.task import ACTION_SCALE, twist_about_z

CYCLE_OFFSET = 0.15
SECONDS = 60.0

_, sim = parts()
options = {"alpha": float(sys.argv[1])} if len(sys.argv) > 1 else {}
grown = training_source(sim, **options).trees[0]
tree = grown.result.tree
low, high = sim.hand.joint_ranges[:, 0], sim.hand.joint_ranges[:, 1]


def best_cycle() -> list[int]:
    best, chosen = -np.inf, [0]
    for node in range(1, len(tree)):
        path = tree.path_to(node)  # root first
        for start in path[:-1]:
            offset = np.abs(tree.target[node] - tree.target[start]).mean()
            gain = tree.rotation_z[node] - tree.rotation_z[start]
            if offset < CYCLE_OFFSET and gain > best:
                best, chosen = gain, path[path.index(start) :]
    return chosen


def replay(segment: list[int], hold: int, clip: float) -> str:
    waypoints = tree.target[segment[1:]] - tree.target[segment[0]]
    states = tree.states[segment[0]][None]
    readout = sim.readout(states)
    quat, setpoints = readout.object_quat.copy(), readout.target[0].copy()
    base, turned, cycles, waypoint, held = setpoints.copy(), 0.0, 0, 0, 0
    for step in range(round(SECONDS / sim.hand.control_dt)):
        goal = np.clip(base + waypoints[waypoint], low, high)
        if clip > 0:
            goal = setpoints + np.clip(goal - setpoints, -clip, clip)
        result = sim.step(states, goal[None, None])
        states = result.states[:, 0]
        readout = sim.readout(states)
        turned += float(twist_about_z(quat, readout.object_quat)[0])
        quat, setpoints = readout.object_quat.copy(), readout.target[0].copy()
        now = (step + 1) * sim.hand.control_dt
        if result.diverged[0] or sim.dropped(readout)[0]:
            return f"dropped at {now:.1f} s after {cycles} whole cycles, {turned:+.2f} rad"
        held += 1
        if held == hold:
            held, waypoint = 0, waypoint + 1
            if waypoint == len(waypoints):
                waypoint, cycles, base = 0, cycles + 1, setpoints.copy()
    return f"held {SECONDS:.0f} s, {cycles} cycles, {turned:+.2f} rad"


paths = grown.paths.paths
edges = np.array([(a, b) for path in paths for a, b in itertools.pairwise(path)])
edges = np.unique(edges, axis=0)
jumps = np.abs(tree.target[edges[:, 1]] - tree.target[edges[:, 0]])
print(
    f"tree {grown.result.key}: {len(edges)} distinct path edges; "
    f"{(jumps > ACTION_SCALE).any(axis=1).mean():.2f} move some setpoint by more than "
    f"{ACTION_SCALE} rad, {(jumps > ACTION_SCALE).mean():.2f} of all joint moves do"
)
segment = best_cycle()
offset = np.abs(tree.target[segment[-1]] - tree.target[segment[0]]).mean()
print(
    f"best cycle: nodes {segment[0]} -> {segment[-1]}, {len(segment) - 1} edges, "
    f"{tree.rotation_z[segment[-1]] - tree.rotation_z[segment[0]]:+.2f} rad in the tree, "
    f"setpoints ending {offset:.3f} rad per joint from the start"
)
for hold, clip, what in (
    (1, 0.0, "as the tree made it"),
    (2, 0.0, "two steps per waypoint"),
    (1, ACTION_SCALE, "at the action limit, one step per waypoint"),
    (3, ACTION_SCALE, "at the action limit, three steps per waypoint"),
):
    print(f"  {what}: {replay(segment, hold, clip)}")

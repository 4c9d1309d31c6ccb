"""Where a run's gap to ``hold`` on the evaluation set comes from: its stored evaluation split
into the episodes it dropped and the ones it held, each against ``hold``'s return from the
same start states, with the rotation the held episodes turned (the gait reward pays 10
per rad: its rotation term is a rate in rad/s, summed over 0.1-s steps). Reads
``evaluation.json`` only; nothing is run.

python docs/measurements/return_split.py HOLD_RUN RUN...
"""

from __future__ import annotations

import sys

from common import stored_episodes

from rxr_bench.envs import load_task

hold = stored_episodes(sys.argv[1])
steps = load_task("gait").episode_steps  # a held episode runs them all
print(f"hold: {hold['returns'].mean():+.2f} over {len(hold['returns'])} states ({steps} steps)")
for run in sys.argv[2:]:
    mine = stored_episodes(run)
    if len(mine["returns"]) != len(hold["returns"]):
        sys.exit(f"{run}: {len(mine['returns'])} episodes, hold has {len(hold['returns'])}")
    dropped = mine["held_steps"] < steps
    gap = mine["returns"] - hold["returns"]
    share = dropped.mean()
    held = ~dropped
    print(
        f"{run}: {mine['returns'].mean():+.2f}, {gap.mean():+.2f} against hold = dropped "
        f"{share:.2f} x {gap[dropped].mean() if dropped.any() else 0.0:+.1f} + held "
        f"{held.mean():.2f} x {gap[held].mean() if held.any() else 0.0:+.2f} (the held "
        f"episodes turned {mine['rotation_z'][held].mean() if held.any() else 0.0:+.2f} rad)"
    )

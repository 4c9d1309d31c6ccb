"""Go-to-root: reorient the object to the root (initial grasp) orientation (paper sec. 5.1).

The paper: "the reward function and success criteria are identical to the arbitrary
reorientation task except with fixed canonical orientation as the goal", so every constant
is reorient's; the policy sees the current orientation but not the (fixed) goal.
"""

from __future__ import annotations

from rxr_bench.task import Task
from rxr_bench_plugins.tasks.reorient import Reorient


class GoToRoot(Reorient):
    name = "g2r"
    version = "1"
    includes_goal = False
    goal_for = Task.goal_for  # the root orientation

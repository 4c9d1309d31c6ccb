"""How many start states survive setpoint noise, and what `hold` scores on the ones that do.

For the cube (small budget): of the evaluation trees' path nodes that hold a whole episode
(the states evaluation set v3 draws from) and of the main job's rxr_tree training resets
(seed 0), the share that also holds through ``--trials`` draws of ``--seconds`` s of
setpoints redrawn every control period with std ``--jitter`` rad about their own (the
``jitter`` motion of fragility.py, as a check: :class:`rxr_bench.resets.StabilityCheck`);
then an evaluation set drawn as v3 is, from those states only, and `hold` on it.

python docs/measurements/robust.py [--jitter R] [--seconds S] [--trials N]
"""

from __future__ import annotations

import argparse

from common import hold, jitter_check, keep_robust, parts, summary, training_source

from rxr_bench.budgets import get_budget
from rxr_bench.evaluation.evalset import build_eval_set
from rxr_bench.training.validation import Validator

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--jitter", type=float, default=0.0375)
parser.add_argument("--seconds", type=float, default=10.0)
parser.add_argument("--trials", type=int, default=2)
args = parser.parse_args()
task, sim = parts()
budget = get_budget("small")
check = jitter_check(args.jitter, args.seconds, args.trials)
plain = build_eval_set(sim, task, "cube", budget)
robust = build_eval_set(sim, task, "cube", budget, also=check, progress=True)
source = training_source(sim)
before = keep_robust(source, sim, check)
print(f"check {check.tag}")
print(f"evaluation trees: {plain.candidates} of {plain.path_nodes} path nodes hold an episode, "
      f"{robust.candidates} also hold the jitter")  # fmt: skip
print(f"training resets: {before} hold an episode, {len(source.reset_states)} also the jitter")
for name, states in (("evaluation set v3", plain), ("jitter-robust set", robust)):
    print(
        f"  hold on {name} ({states.digest[:16]}): {summary(Validator(task, sim, states)(hold, 0))}"
    )

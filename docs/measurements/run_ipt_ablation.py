"""``rxr-bench`` with one part of ``ipt`` pre-training left out, named by $IPT_ABLATE:
``critic`` (no critic pre-training: PPO starts from the untrained critic, with the actor IPT
made). The run records the method as usual (``rxr_ipt``); its directory and the A/B record
say what was left out. Used for docs/learning.md rows AE:

IPT_ABLATE=critic python docs/measurements/run_ipt_ablation.py run --method rxr_ipt \\
    --task gait --object cube --seed 0
"""

from __future__ import annotations

import os
import sys

from rxr_bench.cli import main
from rxr_bench_plugins.pretraining.ipt import ImitationPretraining

ABLATIONS = ("critic",)

if os.environ.get("IPT_ABLATE") not in ABLATIONS:
    sys.exit(f"IPT_ABLATE must be one of {', '.join(ABLATIONS)}")
ImitationPretraining._pretrain_critic = lambda self, context: {"critic": "left out"}  # type: ignore[method-assign]
sys.exit(main())

"""``rxr-bench`` with the ``ipt`` pre-training's ``beta`` option set to $IPT_BETA (the option has
no command-line flag; the paper's value, 2, is the default). Used for docs/learning.md row X6:

IPT_BETA=1 python docs/measurements/run_with_ipt_beta.py run --method rxr_ipt --task gait \\
    --object cube --ppo init_std=0.05
"""

from __future__ import annotations

import os
import sys

from rxr_bench.cli import main
from rxr_bench.specs import ComponentSpec

_defaults = ComponentSpec.defaults


def _with_beta(self: ComponentSpec) -> dict:
    values = _defaults(self)
    if self.name == "ipt" and "beta" in values:
        values["beta"] = float(os.environ["IPT_BETA"])
    return values


ComponentSpec.defaults = _with_beta  # type: ignore[method-assign]
sys.exit(main())

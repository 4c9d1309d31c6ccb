"""Built-in pretraining schemes: imitation pre-training (paper Alg. 3)."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import Option, PretrainingSpec


@hookimpl
def register_pretraining(register: Callable[[PretrainingSpec], None]) -> None:
    register(
        PretrainingSpec(
            name="ipt",
            description="Imitation pre-training: BC on tree paths, then critic pre-training",
            factory="rxr_bench_plugins.pretraining.ipt:ImitationPretraining",
            version="6",
            options=(
                Option("beta", float, 2.0, "action label scale (paper: 2)"),
                Option(
                    "window",
                    int,
                    1,
                    "path nodes each state is observed from as an episode's start: itself "
                    "and its window - 1 nearest ancestors (start-relative tasks)",
                ),
            ),
            needs_tree=True,
        )
    )

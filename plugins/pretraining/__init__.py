"""Built-in pretraining schemes: imitation pre-training (paper Alg. 3)."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import PretrainingSpec


@hookimpl
def register_pretraining(register: Callable[[PretrainingSpec], None]) -> None:
    register(
        PretrainingSpec(
            name="ipt",
            description="Imitation pre-training: BC on tree paths, then critic pre-training",
            factory=None,
            needs_tree=True,
        )
    )

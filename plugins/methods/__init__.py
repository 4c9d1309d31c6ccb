"""Built-in methods: the paper's named combinations of reset source and pretraining, and the
reference policies that learn nothing (``hold``, ``random``) every table is read against."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import MethodSpec

_METHODS = (
    ("rxr", "rxr_tree", None, "R×R: resets from G-RRT tree paths"),
    ("rxr_ipt", "rxr_tree", "ipt", "R×R + IPT: tree resets and imitation pre-training"),
    ("sgs", "sgs", None, "Stable grasp sampler resets"),
    ("er", "er", None, "Explored restarts (uniform restart scheme)"),
    ("fi", "fi", None, "Fixed initialisation"),
    ("fi_ipt", "fi", "ipt", "Fixed initialisation + imitation pre-training from the tree"),
    ("gc", "gc", None, "Fixed initialisation + gravity curriculum"),
)


_REFERENCES = (
    ("hold", "Reference, untrained: zero actions, the setpoints held"),
    ("random", "Reference, untrained: actions drawn uniformly from the action space"),
)


@hookimpl
def register_methods(register: Callable[[MethodSpec], None]) -> None:
    for name, reset_source, pretraining, description in _METHODS:
        register(
            MethodSpec(
                name=name,
                description=description,
                reset_source=reset_source,
                pretraining=pretraining,
            )
        )
    for name, description in _REFERENCES:
        register(MethodSpec(name=name, description=description, reference_policy=name))

"""Built-in evaluation protocols: returns, success rate and real-hand revolutions."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import Option, ProtocolSpec


@hookimpl
def register_protocols(register: Callable[[ProtocolSpec], None]) -> None:
    register(
        ProtocolSpec(
            name="returns",
            description="Mean episode return on the fixed evaluation reset set",
            factory="rxr_bench_plugins.protocols.returns:Returns",
        )
    )
    register(
        ProtocolSpec(
            name="success_rate",
            description="Fraction of evaluation episodes that end in success",
            factory="rxr_bench_plugins.protocols.success_rate:SuccessRate",
            tasks=("g2r", "reorient"),
        )
    )
    register(
        ProtocolSpec(
            name="revolutions",
            description="Real-hand protocol: median whole revolutions before a drop, mean speed",
            factory="rxr_bench_plugins.protocols.revolutions:Revolutions",
            tasks=("gait",),
            version="3",
            options=(
                Option("trials", int, 10, "consecutive trials (paper: 10)"),
                Option("trial_seconds", float, 60.0, "longest trial, s (ends earlier at a drop)"),
            ),
        )
    )

"""Built-in evaluation protocols: returns, success rate and real-hand revolutions."""

from __future__ import annotations

from collections.abc import Callable

from rxr_bench import hookimpl
from rxr_bench.specs import ProtocolSpec


@hookimpl
def register_protocols(register: Callable[[ProtocolSpec], None]) -> None:
    register(
        ProtocolSpec(
            name="returns",
            description="Mean episode return on the fixed evaluation reset set",
            factory=None,
        )
    )
    register(
        ProtocolSpec(
            name="success_rate",
            description="Fraction of evaluation episodes that end in success",
            factory=None,
            tasks=("g2r", "reorient"),
        )
    )
    register(
        ProtocolSpec(
            name="revolutions",
            description="Real-hand protocol: median whole revolutions before a drop, mean speed",
            factory=None,
            tasks=("gait",),
        )
    )

"""Result regression checks: runs against a stored leaderboard (``rxr-bench compare``).

A cell regresses when its interquartile mean falls below the baseline cell's 95 % interval
(below its IQM when the baseline has a single seed and so no interval); it improves when it
rises above the interval, and is unchanged otherwise. Every leaderboard metric is "higher is
better" unless its protocol lists it in ``lower_is_better`` (then the test is mirrored).
Only cells present in both are compared; tables of different budgets or versions are refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rxr_bench.errors import UsageError

MATCHED_FIELDS = (
    "budget",
    "budget_version",
    "suite_version",
    "protocol_version",
    "eval_set_version",
    "task_version",
)


@dataclass
class CellChange:
    task: str
    protocol: str
    metric: str
    object: str
    simulator: str
    method: str
    baseline: dict[str, Any]
    current: dict[str, Any]
    verdict: str
    """"regression", "improvement" or "unchanged"."""

    @property
    def difference(self) -> float:
        return float(self.current["iqm"] - self.baseline["iqm"])


def _key(table: dict[str, Any]) -> tuple[str, str, str]:
    return (table["task"], table["protocol"], table["metric"])


def _verdict(baseline: dict[str, Any], current: float, lower_is_better: bool) -> str:
    low, high = baseline["ci_low"], baseline["ci_high"]
    if math.isnan(low) or math.isnan(high):
        low = high = baseline["iqm"]
    if lower_is_better:
        current, low, high = -current, -high, -low
    if current < low:
        return "regression"
    if current > high:
        return "improvement"
    return "unchanged"


def compare(current: dict[str, Any], baseline: dict[str, Any]) -> list[CellChange]:
    """Every cell in both leaderboards (as :func:`rxr_bench.results.leaderboard.build` makes
    them)."""
    ours = {_key(t): t for t in current["tables"]}
    changes = []
    for table in baseline["tables"]:
        mine = ours.get(_key(table))
        if mine is None:
            continue
        for name in MATCHED_FIELDS:
            if str(mine.get(name)) != str(table.get(name)):
                raise UsageError(
                    f"refusing to compare {'/'.join(_key(table))}: the runs have {name} "
                    f"{mine.get(name)}, the baseline {table.get(name)}"
                )
        lower = table.get("lower_is_better", False)
        rows = {(r["object"], r["simulator"]): r for r in mine["rows"]}
        for row in table["rows"]:
            other = rows.get((row["object"], row["simulator"]))
            if other is None:
                continue
            for method, cell in row["cells"].items():
                if method not in other["cells"]:
                    continue
                now = other["cells"][method]
                changes.append(
                    CellChange(
                        table["task"],
                        table["protocol"],
                        table["metric"],
                        row["object"],
                        row["simulator"],
                        method,
                        cell,
                        now,
                        _verdict(cell, now["iqm"], lower),
                    )
                )
    if not changes:
        raise UsageError("no cell of the runs is in the baseline: nothing to compare")
    return changes


def format_changes(changes: list[CellChange]) -> str:
    header = [
        "task",
        "protocol",
        "metric",
        "object",
        "simulator",
        "method",
        "baseline",
        "current",
        "difference",
        "verdict",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    from rxr_bench.results.leaderboard import cell_text

    for c in changes:
        lines.append(
            "| "
            + " | ".join(
                [
                    c.task,
                    c.protocol,
                    c.metric,
                    c.object,
                    c.simulator,
                    c.method,
                    cell_text(c.baseline),
                    cell_text(c.current),
                    f"{c.difference:+.2f}",
                    c.verdict.upper() if c.verdict == "regression" else c.verdict,
                ]
            )
            + " |"
        )
    regressions = sum(c.verdict == "regression" for c in changes)
    lines.append("")
    lines.append(
        f"{len(changes)} cells compared: {regressions} regressions, "
        f"{sum(c.verdict == 'improvement' for c in changes)} improvements."
    )
    return "\n".join(lines) + "\n"

"""``rxr-bench rescore``: stored evaluations brought to a protocol's current version.

A protocol version that changes only how recorded outcomes are summarised, not which
episodes run nor what each records, lists the older versions it can rescore
(:attr:`rxr_bench.protocols.Protocol.rescores`). Rescoring a run directory rewrites,
atomically, every stored result of such a version: the run's ``evaluation.json``, its
evaluations on other engines (``engines/``) and on hardware targets (``targets/``). The
episodes' outcomes stay as they were; the version and metrics change, and the result keeps
``rescored_from`` (the old version and its metrics). Nothing is simulated, so a run without a
checkpoint (a shipped table's) can be rescored, and rescoring twice changes nothing. A result
of a version the protocol cannot rescore is left as it is (the leaderboard keeps it out of
the current version's tables).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from rxr_bench.atomic import write_json
from rxr_bench.cross_engine import ENGINES_DIR
from rxr_bench.hand import HAND
from rxr_bench.hardware import TARGETS_DIR, TrialResult, summarise_trials
from rxr_bench.protocols import Protocol, load_protocols


@dataclass(frozen=True)
class Rescored:
    """One stored result brought to its protocol's current version."""

    file: str
    """The file, relative to the run directory."""
    protocol: str
    old_version: str
    new_version: str
    changed: dict[str, tuple[float, float]]
    """Metrics whose value changed: old, new."""

    def describe(self) -> str:
        changes = ", ".join(f"{k} {a:.4g} -> {b:.4g}" for k, (a, b) in self.changed.items())
        return (
            f"{self.file}: {self.protocol} v{self.old_version} -> v{self.new_version}"
            f" ({changes or 'no metric changed'})"
        )


def current_protocols() -> dict[str, Protocol]:
    """Every registered, built protocol, with its default options, by name."""
    return {protocol.name: protocol for protocol in load_protocols()}


def rescore_run(run_dir: Path, protocols: dict[str, Protocol] | None = None) -> list[Rescored]:
    """Rescore every stored result of ``run_dir`` that its protocol can bring to the current
    version; returns what changed (nothing when all are current or cannot be rescored)."""
    protocols = current_protocols() if protocols is None else protocols
    done: list[Rescored] = []
    evaluations = [run_dir / "evaluation.json", *sorted((run_dir / ENGINES_DIR).glob("*.json"))]
    for path in evaluations:
        data = _read(path)
        if isinstance(data, dict) and isinstance(data.get("protocols"), dict):
            changes = _rescore_protocols(data["protocols"], protocols, _name(path, run_dir))
            if changes:
                write_json(path, data)
                done.extend(changes)
    for path in sorted((run_dir / TARGETS_DIR).glob("*.json")):
        data = _read(path)
        if isinstance(data, dict) and data.get("complete"):
            change = _rescore_target(data, protocols, _name(path, run_dir))
            if change is not None:
                write_json(path, data)
                done.append(change)
    return done


def _rescore_protocols(
    results: dict[str, Any], protocols: dict[str, Protocol], file: str
) -> list[Rescored]:
    changes = []
    for name, result in results.items():
        protocol = protocols.get(name)
        old = str(result.get("version"))
        if protocol is None or old == protocol.version or old not in protocol.rescores:
            continue
        metrics = protocol.score_stored(result["per_episode"], HAND.control_dt)
        changes.append(_apply(result, result, protocol, metrics, file, name, old))
    return changes


def _rescore_target(
    data: dict[str, Any], protocols: dict[str, Protocol], file: str
) -> Rescored | None:
    header = data.get("protocol", {})
    name, old = header.get("name"), str(header.get("version"))
    protocol = protocols.get(name)
    if protocol is None or old == protocol.version or old not in protocol.rescores:
        return None
    metrics = summarise_trials([_trial(t) for t in data["trials"]])
    return _apply(data, header, protocol, metrics, file, name, old)


def _apply(
    holder: dict[str, Any],
    header: dict[str, Any],
    protocol: Protocol,
    metrics: dict[str, float],
    file: str,
    name: str,
    old: str,
) -> Rescored:
    """Write ``metrics`` into ``holder`` and the new version into ``header``."""
    before = {k: float(v) for k, v in holder["metrics"].items()}
    header["rescored_from"] = {"version": old, "metrics": before}
    header["version"] = protocol.version
    holder["metrics"] = {k: float(v) for k, v in metrics.items()}
    changed = {
        k: (before[k], holder["metrics"][k])
        for k in holder["metrics"]
        if k in before and not math.isclose(before[k], holder["metrics"][k], rel_tol=1e-9)
    }
    return Rescored(file, name, old, protocol.version, changed)


def _trial(stored: dict[str, Any]) -> TrialResult:
    known = {f.name for f in fields(TrialResult)}
    values = {k: (math.nan if v is None else v) for k, v in stored.items() if k in known}
    return TrialResult(**values)


def _read(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _name(path: Path, run_dir: Path) -> str:
    return str(path.relative_to(run_dir))

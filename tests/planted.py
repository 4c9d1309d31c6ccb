"""Run directories with planted results, as the runner writes them, for leaderboard and
plot tests (every number in them is known)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

OBJECTS = {"cube": "easy", "sphere": "easy", "U": "hard"}


def plant_run(
    root: Path,
    method: str,
    obj: str,
    seed: int,
    value: float,
    *,
    budget: str = "mini",
    budget_version: str = "1",
    suite: str = "0.1",
    status: str = "complete",
    eval_digest: str = "e0",
    commit: str = "abcdef1234567890",
    ppo: dict | None = None,
    engine: str = "4.0.0",
) -> Path:
    """A run directory as the runner writes it, with a planted evaluation."""
    directory = root / f"{method}-{obj}-{budget}-s{seed}"
    directory.mkdir(parents=True)
    components = {
        key: {"name": name, "version": "1"}
        for key, name in (("method", method), ("task", "gait"), ("object", obj),
                          ("simulator", "mujoco"), ("reset_source", "x"))
    }  # fmt: skip
    config = {
        "request": {"method": method, "task": "gait", "object": obj, "simulator": "mujoco",
                    "seed": seed, **({"ppo": ppo} if ppo else {})},
        "budget": {"name": budget, "version": budget_version},
        "suite_version": suite,
        "git_commit": commit,
        "components": components,
    }  # fmt: skip
    (directory / "config.json").write_text(json.dumps(config))
    (directory / "status.json").write_text(json.dumps({"status": status}))
    evaluation = {
        "eval_set": {"version": "1", "digest": eval_digest},
        "engine": {"name": "mujoco", "mujoco": engine},
        "protocols": {
            "returns": {
                "version": "1",
                "metrics": {"mean_return": value, "drop_rate": 0.5},
                "leaderboard": ["mean_return"],
            },
            "revolutions": {
                "version": "1",
                "metrics": {"median_revolutions": round(value), "mean_speed": value / 10},
                "leaderboard": ["median_revolutions", "mean_speed"],
            },
        },
    }
    if status == "complete":
        (directory / "evaluation.json").write_text(json.dumps(evaluation))
    with (directory / "curve.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["steps", "mean_return", "success_rate"])
        for step in range(0, 1001, 100):
            writer.writerow([step, value * step / 1000, 0.0])
    return directory


def planted(root: Path) -> dict[tuple[str, str], list[float]]:
    """Five seeds of two methods on three objects; returns the planted mean returns."""
    rng = np.random.default_rng(7)
    values = {}
    for method, offset in (("rxr", 5.0), ("fi", 1.0)):
        for obj in OBJECTS:
            scores = (offset + rng.normal(0, 2, size=5)).round(3).tolist()
            values[(method, obj)] = scores
            for seed, score in enumerate(scores):
                plant_run(root, method, obj, seed, score)
    return values

"""``rxr-bench evaluate RUN --simulator OTHER``: a run's policy on another physics engine.

The same task, object, budget and deterministic policy, evaluated on the other engine's
version of the evaluation set (built on that engine exactly as the run's own was built on
its engine: same budget, same rule, its own tree). The result is stored beside the run in
``RUN/engines/<simulator>-evaluation.json``; the leaderboard reads it into "M · <simulator>"
columns with the gap to the run's own engine ("M · <simulator> gap", seed by seed), in tables
of their own ("<protocol> across engines"), so numbers from two engines never share a cell.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rxr_bench.errors import UsageError
from rxr_bench.plugins import get_registry

ENGINES_DIR = "engines"


def engine_result_path(run_dir: Path, simulator: str) -> Path:
    return run_dir / ENGINES_DIR / f"{simulator}-evaluation.json"


def evaluate_on_simulator(
    run_dir: Path,
    simulator: str,
    progress: bool = False,
    record: Path | None = None,
    protocol: str | None = None,
) -> dict[str, Any]:
    """Evaluate the run's policy on ``simulator`` (every protocol, or ``protocol``) and store
    it; returns what was stored."""
    from rxr_bench.budgets import Budget
    from rxr_bench.build import build_simulator
    from rxr_bench.envs import load_task
    from rxr_bench.resolve import RunRequest, resolve_run
    from rxr_bench.runner import RUN_TORCH_THREADS, Run, evaluate_policy, git_commit, write_json
    from rxr_bench.training.ppo import torch_threads

    run = Run(run_dir, progress=progress, log=False)
    config = run.config()
    request = RunRequest(**config["request"])
    registry = get_registry()
    registry.get("simulator", simulator)  # unknown: a usage error with "did you mean"
    if simulator == request.simulator:
        raise UsageError(
            f"{run_dir} was trained on {simulator}: its own evaluation is evaluation.json "
            "(`rxr-bench evaluate RUN` without --simulator)"
        )
    other = RunRequest(**{**config["request"], "simulator": simulator})
    resolve_run(registry, other).require_built()
    budget = Budget(**config["budget"])
    task = load_task(request.task, request.task_options)
    sim = build_simulator(registry, simulator, request.object)
    try:
        with torch_threads(RUN_TORCH_THREADS):
            policy, steps = run.policy(task, sim)  # observations are engine-independent
            evaluation = evaluate_policy(
                policy, task, sim, other, budget, progress, record,
                {**config, "engine": simulator}, only=protocol,
            )  # fmt: skip
    finally:
        sim.close()
    stored = {
        "simulator": simulator,
        "simulator_version": registry.get("simulator", simulator).version,
        "trained_on": request.simulator,
        "checkpoint_steps": steps,
        "git_commit": git_commit(),
        "complete": True,
        **evaluation,
    }
    write_json(engine_result_path(run_dir, simulator), stored)
    return stored


def load_engine_results(run_dir: Path) -> dict[str, dict[str, Any]]:
    """Complete other-engine evaluations stored beside a run, by simulator."""
    results = {}
    for path in sorted((run_dir / ENGINES_DIR).glob("*-evaluation.json")):
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(data, dict) and data.get("complete") and "protocols" in data:
            results[str(data["simulator"])] = data
    return results

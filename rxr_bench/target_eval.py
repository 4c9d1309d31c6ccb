"""``rxr-bench evaluate RUN --target T --protocol revolutions``: a run's policy on a target.

Runs the revolutions protocol (paper sec. 6.2: ten consecutive trials, whole revolutions
before a drop, mean rotation speed) on a hardware target and stores the result beside the
run, in ``RUN/targets/<target>-revolutions.json``, which the leaderboard reads (one column per
target, with the gap to plain simulation). The file is rewritten after every trial, marked
complete only at the end, so an interrupted evaluation keeps its finished trials.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Any

from rxr_bench.build import parse_options
from rxr_bench.envs import load_task
from rxr_bench.errors import RxrBenchError, UsageError
from rxr_bench.hardware import (
    TARGET_PROTOCOLS,
    HardwareTarget,
    TargetContext,
    TrialResult,
    run_trials,
    summarise_trials,
    target_result_path,
)
from rxr_bench.plugins import get_registry
from rxr_bench.resolve import RunRequest


def evaluate_on_target(
    run_dir: Path,
    target_name: str,
    protocol: str = "revolutions",
    option_pairs: list[str] | None = None,
    trials: int | None = None,
    trial_seconds: float | None = None,
    log: bool = True,
) -> dict[str, Any]:
    """Run the protocol on the target and store it beside the run; returns what was stored."""
    from rxr_bench.runner import RUN_TORCH_THREADS, Run, git_commit, write_json
    from rxr_bench.training.ppo import torch_threads

    if protocol not in TARGET_PROTOCOLS:
        raise UsageError(
            f"protocol '{protocol}' cannot run on a hardware target; valid: "
            f"{', '.join(TARGET_PROTOCOLS)}"
        )
    registry = get_registry()
    spec = registry.get("hardware_target", target_name)
    options = parse_options(spec, option_pairs or [])
    protocol_spec = registry.get("protocol", protocol)
    defaults = protocol_spec.defaults()
    trials = defaults["trials"] if trials is None else trials
    trial_seconds = defaults["trial_seconds"] if trial_seconds is None else trial_seconds
    run = Run(run_dir, progress=False, log=False)
    config = run.config()
    request = RunRequest(**config["request"])
    if protocol_spec.tasks and request.task not in protocol_spec.tasks:
        raise UsageError(
            f"protocol '{protocol}' applies to {', '.join(protocol_spec.tasks)}; "
            f"{run_dir} is a '{request.task}' run"
        )
    task = load_task(request.task, request.task_options)
    sim = run._simulator(request)
    try:
        policy, checkpoint_steps = run.policy(task, sim)
    finally:
        sim.close()
    context = TargetContext(request.simulator, request.object, request.task)
    target = spec.load_factory()(context, **options)
    if not isinstance(target, HardwareTarget):
        raise RxrBenchError(
            f"hardware target '{target_name}' factory returned {type(target).__name__}"
        )

    path = target_result_path(run_dir, target_name, protocol)
    record: dict[str, Any] = {
        "target": {**target.describe(), "version": spec.version, "options": options},
        "protocol": {
            "name": protocol,
            "version": protocol_spec.version,
            "trials": trials,
            "trial_seconds": trial_seconds,
        },
        "run": {"request": config["request"], "budget": config["budget"]["name"]},
        "checkpoint_steps": checkpoint_steps,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "git_commit": git_commit(),
        "command": " ".join(sys.argv),
        "complete": False,
        "trials": [],
    }
    done: list[TrialResult] = []

    def on_trial(result: TrialResult) -> None:
        done.append(result)
        record["trials"] = [r.as_dict() for r in done]
        if result.stopped:
            record["stopped"] = result.stopped
        write_json(path, record)
        if log:
            timing = (
                f"; {result.late_periods} late periods, bus {result.bus_ms_mean:.1f} ms/period"
                if math.isfinite(result.bus_ms_mean)
                else ""
            )
            outcome = (
                f"STOPPED after {result.seconds:.1f} s"
                if result.stopped
                else f"{'dropped' if result.dropped else 'held'} after {result.seconds:.1f} s"
            )
            print(
                f"rxr-bench evaluate: {target_name} trial {len(done)}/{trials}: "
                f"{result.revolutions} revolutions, {result.speed:.3f} rad/s, {outcome}{timing}",
                file=sys.stderr,
                flush=True,
            )

    path.parent.mkdir(parents=True, exist_ok=True)
    with torch_threads(RUN_TORCH_THREADS):
        run_trials(target, policy, task, trials, trial_seconds, on_trial)
    record["metrics"] = summarise_trials(done)
    record["complete"] = True
    write_json(path, record)
    return record


def format_target_table(record: dict[str, Any]) -> str:
    """The paper's real-hand table for one run on one target, trial by trial."""
    request = record["run"]["request"]
    protocol = record["protocol"]
    timed = any(trial.get("bus_ms_mean") is not None for trial in record["trials"])
    timing_head = f"  {'late':>4}  {'bus ms (mean/max)':>17}" if timed else ""
    lines = [
        f"{protocol['name']} on {record['target']['name']}: {request['method']} / "
        f"{request['task']} / {request['object']} ({request['simulator']}), "
        f"{protocol['trials']} trials of up to {protocol['trial_seconds']:g} s",
        f"  {'trial':>5}  {'revolutions':>11}  {'rotation (rad)':>14}  {'held (s)':>8}  "
        f"{'speed (rad/s)':>13}  dropped{timing_head}",
    ]
    for i, trial in enumerate(record["trials"], 1):
        outcome = "STOPPED" if trial.get("stopped") else "yes" if trial["dropped"] else "no"
        timing = ""
        if timed:
            mean, most = trial.get("bus_ms_mean"), trial.get("bus_ms_max")
            bus = "-" if mean is None else f"{mean:.1f}/{most:.1f}"
            timing = f"  {trial.get('late_periods', 0):>4}  {bus:>17}"
        lines.append(
            f"  {i:>5}  {trial['revolutions']:>11}  {_angle(trial['rotation']):>14}  "
            f"{trial['seconds']:>8.1f}  {trial['speed']:>13.3f}  {outcome:<7}{timing}"
        )
    if record.get("stopped"):
        lines.append(f"  stopped: {record['stopped']}")
    metrics = record.get("metrics")
    if metrics:
        lines.append(
            f"  median revolutions {metrics['median_revolutions']:g}, mean speed "
            f"{metrics['mean_speed']:.3f} rad/s, drops {metrics['drops']:g}/{len(record['trials'])}"
        )
    return "\n".join(lines)


def _angle(rotation: float | None) -> str:
    return "-" if rotation is None else f"{rotation:.3f}"

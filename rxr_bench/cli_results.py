"""Commands that read results: ``evaluate``, ``leaderboard``, ``compare``, ``rescore``,
``sweep``, ``replay`` and ``plot``."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from rxr_bench.atomic import write_text
from rxr_bench.errors import UsageError
from rxr_bench.plugins import get_registry
from rxr_bench.simulator import engine_label


def format_evaluation(evaluation: dict) -> str:
    """One line per protocol: its metrics, on which evaluation set."""
    eval_set = evaluation["eval_set"]
    weights = evaluation.get("weights")
    chosen = ""
    if weights is not None:
        how = "best on validation" if weights["chosen_by"] == "validation" else "the last"
        chosen = f", weights of step {weights['steps']:,} ({how})"
    lines = [
        f"evaluation on {eval_set['episodes']} states of evaluation set v{eval_set['version']} "
        f"({eval_set['digest']}) on {engine_label(evaluation.get('engine'))}{chosen}:"
    ]
    for name, result in evaluation["protocols"].items():
        metrics = ", ".join(f"{k} {v:.3g}" for k, v in result["metrics"].items())
        where = " from the placed start grasp" if result.get("from_grasp") else ""
        label = f"{name} v{result['version']}"
        lines.append(f"  {label:<16} {metrics} ({result['episodes']} episodes{where})")
    return "\n".join(lines)


def _categories() -> dict[str, str]:
    return {e.spec.name: e.spec.category for e in get_registry().entries("object")}


def _method_order() -> list[str]:
    return [e.spec.name for e in get_registry().entries("method")]


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from rxr_bench.results.leaderboard import build, collect, render

    methods = [m.strip() for m in args.methods.split(",") if m.strip()] if args.methods else None
    collection = collect([Path(p) for p in args.runs], budget=args.budget, methods=methods)
    data = build(collection, _categories(), methods or _method_order())
    text = render(data, args.format)
    if args.out:
        write_text(Path(args.out), text)
        print(f"rxr-bench leaderboard: wrote {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from rxr_bench.results.compare import compare, format_changes
    from rxr_bench.results.leaderboard import build, collect

    baseline_path = Path(args.baseline)
    try:
        baseline = json.loads(baseline_path.read_text())
        baseline["tables"]
    except (OSError, ValueError, KeyError, TypeError):
        raise UsageError(
            f"{baseline_path} is not a leaderboard JSON (make one with "
            "'rxr-bench leaderboard RUNS --format json --out FILE')"
        ) from None
    collection = collect([Path(p) for p in args.runs], budget=args.budget)
    current = build(collection, _categories(), _method_order())
    changes = compare(current, baseline)
    sys.stdout.write(format_changes(changes))
    return 1 if any(c.verdict == "regression" for c in changes) else 0


def cmd_rescore(args: argparse.Namespace) -> int:
    from rxr_bench.results.leaderboard import find_run_dirs
    from rxr_bench.results.rescore import current_protocols, rescore_run

    protocols = current_protocols()
    runs = find_run_dirs([Path(p) for p in args.runs])
    rescored = 0
    for run_dir in runs:
        changes = rescore_run(run_dir, protocols)
        rescored += bool(changes)
        for change in changes:
            print(f"{run_dir}/{change.describe()}")
    print(
        f"rxr-bench rescore: {rescored} of {len(runs)} run directories rescored "
        "(the others hold only current versions, or versions no protocol can rescore)",
        file=sys.stderr,
    )
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    if not (Path(args.run) / "config.json").is_file():  # before importing torch
        raise UsageError(f"{args.run} is not a run directory (no config.json)")
    if args.target is not None:
        if args.simulator is not None:
            raise UsageError("--simulator and --target are separate evaluations; give one")
        return _evaluate_on_target(args)
    if args.record and not args.record.endswith(".mcap"):
        raise UsageError(f"--record needs a .mcap file name, got {args.record}")
    if args.simulator is not None:
        return _evaluate_on_simulator(args)
    if args.protocol is not None or args.target_option or args.trials or args.trial_seconds:
        raise UsageError("--protocol, --target-option, --trials and --trial-seconds need --target")
    from rxr_bench.runner import Run

    run = Run(Path(args.run), progress=False, log=False)
    evaluation = run.evaluate_checkpoint(Path(args.record) if args.record else None)
    if args.write:
        run.write_evaluation(evaluation)
    if args.json:
        print(json.dumps(evaluation, indent=2))
    else:
        print(format_evaluation(evaluation))
    return 0


def _evaluate_on_simulator(args: argparse.Namespace) -> int:
    from rxr_bench.cross_engine import engine_result_path, evaluate_on_simulator

    if args.write:
        raise UsageError(
            "--write rewrites the run's own evaluation.json; an evaluation on another "
            f"--simulator is always stored in {engine_result_path(Path(args.run), args.simulator)}"
        )
    if args.target_option or args.trials or args.trial_seconds:
        raise UsageError("--target-option, --trials and --trial-seconds need --target")
    record = Path(args.record) if args.record else None
    stored = evaluate_on_simulator(
        Path(args.run), args.simulator, record=record, protocol=args.protocol
    )
    if args.json:
        print(json.dumps(stored, indent=2))
    else:
        print(f"on {stored['simulator']} (trained on {stored['trained_on']}):")
        print(format_evaluation(stored))
        print(f"stored in {engine_result_path(Path(args.run), args.simulator)}")
    return 0


def _evaluate_on_target(args: argparse.Namespace) -> int:
    from rxr_bench.target_eval import evaluate_on_target, format_target_table

    if args.write or args.record:
        raise UsageError("--write and --record apply to simulation evaluation, not --target")
    if args.trials is not None and args.trials < 1:
        raise UsageError(f"--trials must be at least 1, got {args.trials}")
    if args.trial_seconds is not None and not args.trial_seconds > 0:
        raise UsageError(f"--trial-seconds must be positive, got {args.trial_seconds}")
    record = evaluate_on_target(
        Path(args.run),
        args.target,
        args.protocol or "revolutions",
        args.target_option,
        args.trials,
        args.trial_seconds,
    )
    if args.json:
        print(json.dumps(record, indent=2))
    else:
        print(format_target_table(record))
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from rxr_bench.results import plots

    out = Path(args.out)
    if args.what == "curves":
        written = plots.learning_curves(
            [Path(p) for p in args.paths],
            out,
            _categories(),
            _method_order(),
            metric=args.metric,
            formats=args.formats,
        )
    else:
        written = plots.tree_growth([Path(p) for p in args.paths], out, formats=args.formats)
    for path in written:
        print(path)
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from rxr_bench.sweep import SweepSpec, check_sweep, parse_seeds, run_sweep

    def names(text: str) -> tuple[str, ...]:
        return tuple(dict.fromkeys(x.strip() for x in text.split(",") if x.strip()))

    spec = SweepSpec(
        methods=names(args.methods),
        tasks=names(args.tasks),
        objects=names(args.objects),
        seeds=parse_seeds(args.seeds),
        budget=args.budget,
        out=Path(args.out).resolve(),
        simulator=args.simulator,
        overrides=tuple(args.set),
        threads=args.threads,
        retries=args.retries,
        task_options=tuple(args.task_option),
    )
    total = len(spec.cells())
    bar = None
    if not args.no_progress and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, desc="sweep", unit="run")

    def on_result(result, finished: int, total: int) -> None:
        line = (
            f"[{finished}/{total}] {result.cell.name}: {result.status}"
            f" ({result.seconds:.0f} s, {result.attempts} attempt(s))"
        )
        if result.status == "failed":
            line += f": {result.error} (log {result.log})"
        if bar is not None:
            bar.write(line)
            bar.update(1)
        else:  # flushed: a sweep in the background logs each run as it ends, not at exit
            print(line, flush=True)

    check_sweep(spec, args.engine, args.workers)
    runs = f"{total} run{'s' if total != 1 else ''}"
    print(f"rxr-bench sweep: {runs} on {args.engine} into {spec.out}", file=sys.stderr)
    try:
        results = run_sweep(spec, args.engine, args.workers, args.address, args.gpus, on_result)
    finally:
        if bar is not None:
            bar.close()
    failed = [r for r in results if r.status == "failed"]
    counts = {s: sum(r.status == s for r in results) for s in ("complete", "skipped", "failed")}
    print(
        f"sweep: {counts['complete']} run, {counts['skipped']} already complete, "
        f"{counts['failed']} failed; summary {spec.out / 'sweep.json'}"
    )
    for result in failed:
        print(f"  FAILED {result.cell.name}: {result.error} (log {result.log})")
    return 1 if failed else 0


def cmd_replay(args: argparse.Namespace) -> int:
    from rxr_bench.recording import read_recording
    from rxr_bench.replay import resimulate, summary

    recording = read_recording(Path(args.file))
    report = summary(recording)
    if args.resimulate is not None:
        report["resimulation"] = resimulate(recording, args.resimulate)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(
            f"{args.file}: {'complete' if report['complete'] else 'cut off (complete chunks read)'}"
        )
        for key in ("task", "object", "simulator", "method", "budget"):
            if key in report["metadata"]:
                print(f"  {key:<10} {report['metadata'][key]}")
        print("  topics")
        for topic, count in report["topics"].items():
            print(f"    {topic:<10} {count} messages")
        print(f"  episodes   {len(report['episodes'])}")
        for episode in report["episodes"]:
            outcome = ", ".join(
                f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                for k, v in episode.items()
                if k not in ("episode", "label", "complete")
            )
            print(f"    {episode['episode']:>3} {episode['label']}: {outcome}")
        for protocol, metrics in report["metrics"].items():
            values = ", ".join(f"{k} {v:.3g}" for k, v in metrics.items())
            print(f"  metrics    {protocol}: {values}")
        if "resimulation" in report:
            r = report["resimulation"]
            verdict = "reproduces" if r["reproduces"] else "DIFFERS"
            print(
                f"  resimulated episode {r['episode']} on {r['simulator']}: {r['steps']} steps, "
                f"max object position error {r['max_position_error']:.3g} m, quaternion "
                f"{r['max_quaternion_error']:.3g}: {verdict} (tolerance {r['tolerance']:g})"
            )
    if "resimulation" in report and not report["resimulation"]["reproduces"]:
        return 1
    return 0


def _formats(text: str) -> tuple[str, ...]:
    formats = tuple(f.strip() for f in text.split(",") if f.strip())
    bad = [f for f in formats if f not in ("png", "svg")]
    if bad or not formats:
        raise argparse.ArgumentTypeError(f"formats must be png and/or svg, got {text!r}")
    return formats


LEADERBOARD_FORMATS = ("markdown", "csv", "html", "json")
"""rxr_bench.results.leaderboard.FORMATS, spelled out so that building the parser (every command)
does not import pandas and scipy; a test checks the two agree."""


def add_parsers(sub) -> None:
    board = sub.add_parser(
        "leaderboard",
        help="aggregate run directories into leaderboard tables",
        description="One table per task, protocol and metric: rows are objects (grouped easy, "
        "medium, hard), columns methods, each cell the interquartile mean over seeds with its "
        "95%% stratified bootstrap interval and the number of seeds. Runs of different "
        "budgets or versions are never put in one table; incomplete runs are listed apart.",
    )
    board.add_argument(
        "runs",
        nargs="*",
        default=["runs"],
        metavar="RUNS",
        help="run directories or folders holding them (default: runs)",
    )
    board.add_argument(
        "--format", default="markdown", choices=LEADERBOARD_FORMATS, help="output format"
    )
    board.add_argument("--budget", help="only runs of this budget")
    board.add_argument(
        "--methods",
        help="only these methods, as columns in this order (comma-separated; "
        "default: every method, alphabetically)",
    )
    board.add_argument("--out", help="write to this file (atomically) instead of stdout")
    board.set_defaults(handler=cmd_leaderboard)

    comp = sub.add_parser(
        "compare",
        help="compare runs with a baseline leaderboard; exit 1 on a regression",
        description="Build the leaderboard of RUNS and compare every cell it shares with the "
        "baseline (a 'leaderboard --format json' file): a cell whose interquartile mean falls "
        "below the baseline's 95%% interval is a regression (exit 1); above it, an improvement. "
        "Prints the table of differences.",
    )
    comp.add_argument("runs", nargs="+", metavar="RUNS", help="run directories or folders")
    comp.add_argument("--baseline", required=True, help="baseline leaderboard JSON file")
    comp.add_argument("--budget", help="only runs of this budget")
    comp.set_defaults(handler=cmd_compare)

    rescore = sub.add_parser(
        "rescore",
        help="bring stored evaluations to the current protocol versions (nothing is re-run)",
        description="Rewrite the stored results (evaluation.json, engines/, targets/) of every "
        "run directory at or below RUNS whose protocol version is older than the current one "
        "and one the protocol can rescore from the outcomes stored (e.g. revolutions v2 to v3: "
        "the same episodes, a new speed). Prints each result changed, old and new metrics; "
        "each result keeps 'rescored_from'. Runs need no checkpoint.",
    )
    rescore.add_argument("runs", nargs="+", metavar="RUNS", help="run directories or folders")
    rescore.set_defaults(handler=cmd_rescore)

    evaluate = sub.add_parser(
        "evaluate",
        help="evaluate a run's checkpoint on the evaluation set, or on a hardware target",
        description="Load a run directory's checkpoint and evaluate it on the fixed "
        "evaluation set of its task, object, simulator and budget. Deterministic: the same "
        "checkpoint always gives the same numbers. With --target, run the revolutions "
        "protocol closed loop on a hardware target instead (sim, sim2real, dynamixel) and "
        "store it in RUN/targets/. With --simulator, evaluate on another physics engine's "
        "version of the evaluation set and store it in RUN/engines/ (the cross-engine gap).",
    )
    evaluate.add_argument("run", metavar="RUN", help="run directory")
    evaluate.add_argument("--write", action="store_true", help="rewrite its evaluation.json")
    evaluate.add_argument("--record", metavar="FILE.mcap", help="record the episodes to MCAP")
    evaluate.add_argument("--json", action="store_true", help="print the evaluation as JSON")
    evaluate.add_argument(
        "--simulator",
        help="evaluate on another physics engine (e.g. pybullet for a MuJoCo-trained run); "
        "stored in RUN/engines/, read by the leaderboard as 'M · <simulator>'",
    )
    evaluate.add_argument(
        "--target",
        help="run the policy closed loop on a hardware target instead (sim, sim2real, "
        "dynamixel; see 'rxr-bench plugins --kind hardware_target'); stored in RUN/targets/",
    )
    evaluate.add_argument(
        "--protocol",
        help="protocol to run on the target (default and only: revolutions), or the one "
        "protocol to run with --simulator (default: all)",
    )
    evaluate.add_argument(
        "--target-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="hardware target option, repeatable",
    )
    evaluate.add_argument("--trials", type=int, help="trials on the target (default: 10)")
    evaluate.add_argument(
        "--trial-seconds", type=float, help="longest trial on the target, s (default: 60)"
    )
    evaluate.set_defaults(handler=cmd_evaluate)

    sweep = sub.add_parser(
        "sweep",
        help="run a grid of methods x tasks x objects x seeds, locally or on Ray",
        description="Expand the grid and carry out every cell as an 'rxr-bench run' into one "
        "folder that 'rxr-bench leaderboard' reads. Rerunning the same command skips complete "
        "runs, resumes interrupted ones and retries failed ones; a failing run never stops the "
        "others. Exits 1 if any run failed.",
    )
    sweep.add_argument("--methods", required=True, help="comma-separated methods")
    sweep.add_argument("--tasks", required=True, help="comma-separated tasks")
    sweep.add_argument("--objects", required=True, help="comma-separated objects")
    sweep.add_argument("--seeds", default="0", help="seeds: 0-4, 0,2,5 (default: 0)")
    sweep.add_argument("--budget", default="small", help="budget (default: small)")
    sweep.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a budget field, repeatable",
    )
    sweep.add_argument("--simulator", default="mujoco", help="physics backend (default: mujoco)")
    sweep.add_argument(
        "--engine",
        default="local",
        choices=("local", "ray"),
        help="local process pool (default) or Ray",
    )
    sweep.add_argument(
        "--workers",
        type=int,
        default=max(1, (os.cpu_count() or 2) // 2),
        help="runs at a time (default: half the CPUs)",
    )
    sweep.add_argument("--threads", type=int, default=1, help="simulator threads per run")
    sweep.add_argument(
        "--task-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="task option for every run, repeatable (e.g. transfer=true)",
    )
    sweep.add_argument("--retries", type=int, default=1, help="retries of a failed run")
    sweep.add_argument("--address", help="Ray cluster address (default: a local Ray)")
    sweep.add_argument("--gpus", type=float, default=0.0, help="GPUs per run on Ray")
    sweep.add_argument("--out", default="runs/sweep", help="results folder")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar")
    sweep.set_defaults(handler=cmd_sweep)

    replay = sub.add_parser(
        "replay",
        help="summarise an MCAP recording, or re-simulate one of its episodes",
        description="Print what an MCAP recording holds (topics, message counts, episodes and "
        "their outcomes, the run's metadata). With --resimulate N, run episode N again from its "
        "recorded initial state and actions and compare the object trajectory (exit 1 if it "
        "differs by more than 1e-9).",
    )
    replay.add_argument("file", metavar="FILE.mcap", help="recording")
    replay.add_argument("--resimulate", type=int, metavar="N", help="episode to re-simulate")
    replay.add_argument("--json", action="store_true", help="print the summary as JSON")
    replay.set_defaults(handler=cmd_replay)

    plot = sub.add_parser(
        "plot",
        help="plot learning curves or tree growth from stored results",
        description="'curves RUNS...': return (or another curve column) against environment "
        "steps, a panel per object category, a line per method with a 95%% band over seeds. "
        "'tree PATHS...': maximum z rotation against expansions (log x), a line per K_max, "
        "from cached trees (.npz files, folders holding them, or run directories).",
    )
    plot.add_argument("what", choices=("curves", "tree"), help="which figure")
    plot.add_argument("paths", nargs="+", metavar="PATH", help="runs, or trees for 'tree'")
    plot.add_argument("--out", required=True, help="output folder")
    plot.add_argument(
        "--metric",
        default="mean_return",
        help="curve column for 'curves': mean_return (default), success_rate, ...",
    )
    plot.add_argument(
        "--formats", type=_formats, default=("png", "svg"), help="png,svg (default both)"
    )
    plot.set_defaults(handler=cmd_plot)

"""The ``rxr-bench`` command line.

Every failure a user can cause ends in one line on stderr and a fixed exit code: 2 for usage
errors (unknown names, bad options), 1 for broken plugins or failed work, 3 for components that
are named by the benchmark but not built yet. Tracebacks are for bugs only.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import NoReturn

import numpy as np

from rxr_bench import SUITE_VERSION, __version__
from rxr_bench.budgets import BUDGETS, DEFAULT_BUDGET
from rxr_bench.errors import RxrBenchError, UsageError
from rxr_bench.plugins import get_registry
from rxr_bench.registry import Registry, kind_label
from rxr_bench.resolve import RunRequest, resolve_run
from rxr_bench.specs import SPEC_TYPES
from rxr_bench.usage_parser import UsageParser


def _component_rows(registry: Registry) -> dict[str, list[dict[str, object]]]:
    rows: dict[str, list[dict[str, object]]] = {}
    for kind in SPEC_TYPES:
        rows[kind] = [
            {
                "name": entry.spec.name,
                "description": entry.spec.description,
                "version": entry.spec.version,
                "built": entry.spec.built,
                "missing": entry.spec.missing(),
                "extra": entry.spec.extra,
                "status": "loaded",
                "plugin": entry.origin.as_dict(),
                "options": [
                    {
                        "name": o.name,
                        "type": o.type.__name__,
                        "default": o.default,
                        "help": o.help,
                    }
                    for o in entry.spec.options
                ],
            }
            for entry in registry.entries(kind)
        ]
    return rows


def cmd_plugins(args: argparse.Namespace) -> int:
    registry = get_registry()
    components = _component_rows(registry)
    if args.kind is not None:
        components = {args.kind: components[args.kind]}
    plugins = [status.as_dict() for status in registry.plugins]
    if args.json:
        print(json.dumps({"components": components, "plugins": plugins}, indent=2))
        return 0
    for kind, rows in components.items():
        print(f"{kind_label(kind)}s:")
        if not rows:
            print("  (none)")
        for row in rows:
            plugin = row["plugin"]
            assert isinstance(plugin, dict)
            built = "" if row["built"] else "  [not built yet]"
            if row["missing"]:
                built += f"  [needs: pip install '{row['extra']}']"
            print(
                f"  {row['name']:<12} v{row['version']:<3} {row['description']}{built}\n"
                f"  {'':<12}      from {plugin['distribution']} {plugin['version']} "
                f"({plugin['module']}), loaded"
            )
    print("plugins:")
    for status in registry.plugins:
        reason = f": {status.error}" if status.error else ""
        print(f"  {status.origin.label()} [{status.origin.entry_point}] {status.status}{reason}")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    if args.threads < 1:
        raise UsageError(f"--threads must be at least 1, got {args.threads}")
    from rxr_bench.budgets import get_budget, override

    if args.resume:
        from rxr_bench.runner import Run

        given = [
            f"--{name.replace('_', '-')}"
            for name in ("method", "task", "object", "simulator", "budget", "seed", "set",
                         "task_option", "ppo", "out", "dry_run")
            if getattr(args, name) is not None and getattr(args, name) is not False
            and getattr(args, name) != []
        ]  # fmt: skip
        if given:
            raise UsageError(
                f"--resume takes the run's own configuration; drop {', '.join(given)} "
                "(--threads, --record and --no-progress may be given)"
            )
        run = Run(
            Path(args.resume),
            progress=not args.no_progress,
            log=not args.no_progress,
            threads=args.threads,
        )
        run.record = Path(args.record) if args.record else None
        run.config()  # a clear error if it is not a run directory
    else:
        missing = [f"--{n}" for n in ("method", "task", "object") if not getattr(args, n)]
        if missing:
            raise UsageError(f"the following arguments are required: {', '.join(missing)}")
        args.simulator = args.simulator or "mujoco"
        args.budget = args.budget or DEFAULT_BUDGET
        args.seed = 0 if args.seed is None else args.seed
        if args.seed < 0:
            raise UsageError(f"--seed must be a non-negative integer, got {args.seed}")
        from rxr_bench.envs import parse_task_options
        from rxr_bench.training.ppo_config import ppo_overrides

        request = RunRequest(
            method=args.method,
            task=args.task,
            object=args.object,
            simulator=args.simulator,
            seed=args.seed,
            task_options=parse_task_options(args.task, args.task_option),
            ppo=ppo_overrides(args.ppo),
        )
        resolved = resolve_run(get_registry(), request)
        budget = override(get_budget(args.budget), args.set)
        if args.dry_run:
            warning = resolved.unused_reset_fields_warning(budget)
            if warning:
                print(f"rxr-bench run: {warning}", file=sys.stderr)
            plan = {
                "suite_version": SUITE_VERSION,
                "budget": budget.as_dict(),
                **resolved.as_dict(),
            }
            if args.json:
                print(json.dumps(plan, indent=2))
            else:
                for key, entry in resolved.components().items():
                    state = "built" if entry.spec.built else "not built yet"
                    print(
                        f"{key:<13} {entry.spec.name} v{entry.spec.version} "
                        f"from {entry.origin.label()} ({state})"
                    )
                print(f"{'budget':<13} {budget.name} v{budget.version}")
            return 0
        resolved.require_built()
        from rxr_bench.runner import Run, default_run_dir  # torch: after the checks

        directory = Path(args.out) if args.out else default_run_dir(request, budget)
        progress = not args.no_progress
        if args.record and not args.record.endswith(".mcap"):
            raise UsageError(f"--record needs a .mcap file name, got {args.record}")
        run = Run.create(resolved, budget, directory, progress=progress, log=not args.no_progress)
        run.threads = args.threads
        run.record = Path(args.record) if args.record else None
    from rxr_bench.interrupts import terminate_as_interrupt

    try:
        with terminate_as_interrupt():
            summary = run.execute()
    except KeyboardInterrupt:
        print(
            f"rxr-bench run: interrupted; the last checkpoint is intact. "
            f"Continue with: rxr-bench run --resume {run.directory}",
            file=sys.stderr,
        )
        return 130
    if args.json:
        print(json.dumps(summary, indent=2, default=str))
    else:
        print(
            f"{summary['method']} / {summary['task']} / {summary['object']} "
            f"({summary['simulator']}, budget {summary['budget']}, seed {summary['seed']}): "
            f"{summary['train_steps_done']} steps in {summary['train_seconds']:.0f} s"
        )
        from rxr_bench.cli_results import format_evaluation

        print(format_evaluation(summary["evaluation"]))
        print(f"run directory: {summary['run_dir']}")
    return 0


def cmd_check_sim(args: argparse.Namespace) -> int:
    from rxr_bench.build import build_simulator, parse_options
    from rxr_bench.checks import run_sim_checks

    registry = get_registry()
    options = parse_options(registry.get("simulator", args.simulator), args.sim_option)
    sim = build_simulator(registry, args.simulator, args.object, options=options)
    try:
        report = run_sim_checks(sim)
    finally:
        sim.close()
    if args.json:
        print(json.dumps(report.as_dict(), indent=2))
    else:
        figures = report.figures
        grasp = figures["grasp"]
        print(f"{report.simulator} / {report.object}")
        print(f"  fingertip kinematics error  {figures['fingertip_max_error_m']:.2e} m")
        print(
            f"  mass / inertia rel. error   {figures['mass_rel_error']:.1e} / "
            f"{figures['inertia_rel_error']:.1e}"
        )
        print(
            f"  grasp over {grasp['seconds']} s            min height {grasp['min_height']:.4f} m "
            f"(drop below {grasp['drop_height']:.4f}), tips in contact "
            f"{grasp['tips_in_contact_start']} -> {grasp['tips_in_contact_end']}"
        )
        repeat = figures["determinism"]
        print(
            f"  determinism                 repeat identical {repeat['repeat_identical']}, "
            f"restore identical {repeat['restore_identical']} (max diff "
            f"{repeat['restore_max_abs_diff']:.1e}) over {repeat['compared_copies']} copies"
        )
        for event in repeat["diverged"]:
            print(
                f"  DIVERGED                    copy {event['copy']} at period {event['period']} "
                f"({event['time_s']} s) of the check's noisy control (0.15 rad): the object's "
                "model is unstable under it"
            )
        print(f"  noisy control               {figures['noisy_control']}")
        print(f"  physics steps/s             {figures['physics_steps_per_s']:.0f}")
        for name, ok in report.passed.items():
            print(f"  {'PASS' if ok else 'FAIL'}  {name}")
    return 0 if report.ok else 1


def _downsample(values: list, points: int = 200) -> list:
    if len(values) <= points:
        return values
    index = np.linspace(0, len(values) - 1, points).round().astype(int)
    return [values[i] for i in index]


def cmd_tree(args: argparse.Namespace) -> int:
    from pathlib import Path

    from rxr_bench.build import build_simulator
    from rxr_bench.envs import load_task
    from rxr_bench.reset_stats import source_statistics
    from rxr_bench.tree.cache import grow_or_load, hold_shares
    from rxr_bench.tree.grrt import TreeParams
    from rxr_bench.tree.space import space_for_task
    from rxr_bench.tree.store import TreeStore

    registry = get_registry()
    registry.get("task", args.task)
    if min(args.nodes, args.kmax, args.batch, args.reset_nodes) < 1 or args.alpha <= 0:
        raise UsageError(
            "--nodes, --reset-nodes, --kmax and --batch must be at least 1 and --alpha positive"
        )
    if args.record and not args.record.endswith(".mcap"):
        raise UsageError(f"--record needs a .mcap file name, got {args.record}")
    sim = build_simulator(registry, args.simulator, args.object)
    params = TreeParams(
        space=space_for_task(args.task),
        kmax=args.kmax,
        batch=args.batch,
        alpha=args.alpha,
        seed=args.seed,
        speed_limit=args.speed_limit,
        min_tips=args.min_tips,
    )
    store = TreeStore(Path(args.cache)) if args.cache else TreeStore()
    try:
        progress = not args.no_progress
        result = grow_or_load(sim, params, args.nodes, store, progress=progress)
        summary = {
            "object": args.object,
            "task": args.task,
            "simulator": args.simulator,
            "params": params.as_dict(),
            "cache_path": str(result.path),
            "key": result.key,
            "loaded_nodes": result.loaded_nodes,
            "complete": result.complete,
            **result.stats,
        }
        summary["history"] = {k: _downsample(v) for k, v in summary["history"].items()}
        if args.record:
            from rxr_bench.recording import Recorder

            with Recorder(
                Path(args.record),
                {
                    "object": args.object,
                    "task": args.task,
                    "simulator": args.simulator,
                    "tree": {"key": result.key, "params": params.as_dict()},
                },
            ) as rec:
                rec.record_tree(result.tree)
        if args.hold_sample > 0:
            # The same plain drop test for every tree, so a stricter growth check's effect
            # on how long states really hold shows.
            summary["hold_shares"] = hold_shares(sim, result.tree, sample=args.hold_sample)
            # What the rxr_tree source hands out from this tree, with a fresh check of a
            # sample: the source itself, on the tree just grown or loaded.
            source = registry.get("reset_source", "rxr_tree").load_factory()(
                sim, args.task, seed=args.seed, nodes=len(result.tree),
                reset_nodes=args.reset_nodes, kmax=args.kmax, batch=args.batch, alpha=args.alpha,
                tree_seed=args.seed, speed_limit=args.speed_limit or 0.0,
                min_tips=args.min_tips, progress=progress, store=store,
            )  # fmt: skip
            assert source.result.key == result.key, "the source must read this very tree"
            summary["reset_states"] = source_statistics(
                sim, source, load_task(args.task), sample=args.hold_sample
            )
    finally:
        sim.close()
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"tree {summary['key']} ({args.object}, {args.task}, {args.simulator})")
        print(f"  cache            {summary['cache_path']}")
        print(f"  nodes            {summary['nodes']} ({summary['loaded_nodes']} from cache)")
        print(f"  expansions       {summary['expansions_attempted']}")
        rate = summary["nodes_per_second"]
        print(f"  growth           {summary['seconds']:.1f} s, {rate:.1f} nodes/s")
        print(f"  max z rotation   {summary['max_rotation_z']:.3f} rad")
        if "hold_shares" in summary:
            print(f"  still held after {summary['hold_shares']}")
            resets = summary["reset_states"]
            print(
                f"  reset states     {resets['reset_states']} of {resets['path_nodes']} path "
                f"nodes hold {resets['episode_seconds']:g} s; a fresh check of "
                f"{resets['sampled']}: {resets['holds_episode']:.2f} hold"
            )
    return 0 if result.complete else 1


def cmd_resets(args: argparse.Namespace) -> int:
    import inspect

    from rxr_bench.budgets import get_budget, reset_source_sizes
    from rxr_bench.build import build_simulator
    from rxr_bench.envs import load_task
    from rxr_bench.reset_stats import source_statistics, state_statistics

    registry = get_registry()
    names = args.sources.split(",") if args.sources else registry.names("reset_source")
    specs = [registry.get("reset_source", name) for name in names]
    task = load_task(args.task)
    budget = get_budget(args.budget)
    if args.sample < 1:
        raise UsageError(f"--sample must be at least 1, got {args.sample}")
    sigmas = _sigmas(args.noise)
    sim = build_simulator(registry, args.simulator, args.object, options={"nthread": 2})
    sized = reset_source_sizes(budget)
    report = {}
    try:
        for spec in specs:
            options = {k: v for k, v in sized.items() if k in spec.defaults()}
            factory = spec.load_factory()
            takes = "progress" in inspect.signature(factory).parameters
            progress = {"progress": True} if takes else {}
            source = factory(sim, args.task, seed=args.seed, **options, **progress)
            report[spec.name] = source_statistics(
                sim, source, task, sample=args.sample, sigmas=sigmas
            )
        if args.eval_set:
            from rxr_bench.evaluation.evalset import build_eval_set

            eval_set = build_eval_set(sim, task, args.object, budget, progress=True)
            report[EVAL_SET_ROW] = state_statistics(
                sim, eval_set.states, task, sample=args.sample, sigmas=sigmas
            )
    finally:
        sim.close()
    if args.json:
        header = {"object": args.object, "task": args.task, "budget": budget.name}
        print(json.dumps({**header, "sources": report}, indent=2))
    else:
        for name, row in report.items():
            noise = "  ".join(
                f"under noise {sigma} {share:.2f}"
                for sigma, share in row["holds_under_noise"].items()
            )
            print(
                f"{name:<9} states {row['reset_states']:>6}  stable {row['stable']:.2f}  "
                f"holds {row['episode_seconds']:g} s {row['holds_episode']:.2f}  {noise}  "
                f"yaw coverage {row['yaw_coverage']:.2f}  orientation coverage "
                f"{row['orientation_coverage']:.2f}"
            )
    return 0


EVAL_SET_ROW = "eval_set"
"""The evaluation set's row in ``rxr-bench resets --eval-set``."""


def _sigmas(text: str) -> tuple[float, ...]:
    try:
        sigmas = tuple(float(part) for part in text.split(","))
    except ValueError:
        raise UsageError(f"--noise must be comma-separated numbers, got {text!r}") from None
    if not all(0 <= sigma <= 1 for sigma in sigmas):
        raise UsageError(f"--noise values must be within 0..1 (of the action space), got {text}")
    return sigmas


def build_parser() -> argparse.ArgumentParser:
    parser = UsageParser(
        prog="rxr-bench",
        description="Benchmark suite for exploration methods in dexterous in-hand manipulation.",
    )
    parser.add_argument(
        "--version", action="version", version=f"rxr-bench {__version__} (suite {SUITE_VERSION})"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=UsageParser)
    sub.required = True

    plugins = sub.add_parser(
        "plugins",
        help="list every registered component and plugin",
        description="List every registered component by kind, with the plugin, distribution "
        "and version it came from, and the load status of every plugin.",
    )
    plugins.add_argument("--json", action="store_true", help="print the listing as JSON")
    plugins.add_argument(
        "--kind", choices=list(SPEC_TYPES), help="list only components of this kind"
    )
    plugins.set_defaults(handler=cmd_plugins)

    run = sub.add_parser(
        "run",
        help="run a method on a task and object (the main job)",
        description="Resolve a method, task, object and simulator by name, then grow or load "
        "the tree, pre-train, train and evaluate.",
    )
    run.add_argument("--method", help="method name (see 'rxr-bench plugins')")
    run.add_argument("--task", help="task name: gait, g2r, reorient, ...")
    run.add_argument("--object", help="object name: sphere, cube, ..., U")
    run.add_argument("--simulator", help="physics backend (default: mujoco)")
    run.add_argument(
        "--budget", help=f"budget: smoke, mini, small, medium, paper (default: {DEFAULT_BUDGET})"
    )
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one budget field, repeatable (e.g. train_steps=20000)",
    )
    run.add_argument(
        "--ppo",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one PPO hyper-parameter, repeatable (e.g. learning_rate=1e-3; the "
        "fields and their reasons: rxr_bench/training/ppo_config.py); kept out of the default's "
        "leaderboard column",
    )
    run.add_argument("--seed", type=int, help="random seed (default: 0)")
    run.add_argument(
        "--task-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="task option, repeatable, e.g. transfer=true target_speed=0.4 for gait (see "
        "'rxr-bench plugins --kind task')",
    )
    run.add_argument("--out", help="run directory (default: runs/<method>-<task>-...-s<seed>)")
    run.add_argument("--resume", metavar="DIR", help="continue an interrupted run directory")
    run.add_argument(
        "--dry-run",
        action="store_true",
        help="resolve and validate the components, print the plan, and stop",
    )
    run.add_argument(
        "--threads", type=int, default=2, help="simulator threads (MuJoCo; default: 2)"
    )
    run.add_argument("--record", metavar="FILE.mcap", help="record the evaluation episodes")
    run.add_argument("--no-progress", action="store_true", help="no progress display")
    run.add_argument("--json", action="store_true", help="print the final summary as JSON")
    run.set_defaults(handler=cmd_run)

    check = sub.add_parser(
        "check-sim",
        help="run the model checks on one simulator backend and object",
        description="Check a backend against the benchmark definitions: fingertip kinematics, "
        "object mass and inertia, the initial grasp holding for 2 s palm down, determinism "
        "(repeat and restore), 1 s of noisy control without warnings, and speed. Exits 1 if "
        "any check fails.",
    )
    check.add_argument("--simulator", default="mujoco", help="physics backend (default: mujoco)")
    check.add_argument("--object", required=True, help="object name: sphere, cube, ..., U")
    check.add_argument(
        "--sim-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="simulator option, repeatable (see 'rxr-bench plugins --kind simulator')",
    )
    check.add_argument("--json", action="store_true", help="print the figures as JSON")
    check.set_defaults(handler=cmd_check_sim)

    tree = sub.add_parser(
        "tree",
        help="grow (or load from the cache) a G-RRT tree and print its statistics",
        description="Grow a G-RRT tree for an object and task (or load it from the "
        "content-addressed cache, resuming growth if more nodes are asked for), then print "
        "its growth statistics, its cache path, the share of its states that still hold "
        "the object after 2, 4 and 6 s, and the reset states the rxr_tree source hands out "
        "from it: path nodes that hold a whole episode, with the share of a sample that "
        "hold when simulated afresh. Sizes default to the default budget's. Exits 1 if "
        "growth hit its attempt limit.",
    )
    tree.add_argument("--object", required=True, help="object name: sphere, cube, ..., U")
    tree.add_argument("--task", default="gait", help="task the tree serves (default: gait)")
    tree.add_argument(
        "--nodes",
        type=int,
        default=BUDGETS[DEFAULT_BUDGET].tree_nodes,
        help=f"tree size (default: {BUDGETS[DEFAULT_BUDGET].tree_nodes:,}, the "
        f"{DEFAULT_BUDGET} budget's)",
    )
    tree.add_argument(
        "--reset-nodes",
        type=int,
        default=BUDGETS[DEFAULT_BUDGET].reset_nodes,
        help=f"path nodes the resets are selected from (default: "
        f"{BUDGETS[DEFAULT_BUDGET].reset_nodes:,})",
    )
    tree.add_argument("--kmax", type=int, default=16, help="actions per expansion (default: 16)")
    tree.add_argument(
        "--batch",
        type=int,
        default=1,
        help="expansions drawn together, stepped and held in one call: the width a GPU "
        "backend needs (default: 1, Alg. 1 as written; another batch grows another tree)",
    )
    tree.add_argument(
        "--alpha", type=float, default=0.15, help="action noise std, rad (default: 0.15)"
    )
    tree.add_argument("--seed", type=int, default=0, help="growth seed (default: 0)")
    tree.add_argument("--simulator", default="mujoco", help="physics backend (default: mujoco)")
    tree.add_argument(
        "--speed-limit",
        type=float,
        default=None,
        help="stricter stability check: object speed limit at the end of the hold, m/s",
    )
    tree.add_argument(
        "--min-tips",
        type=int,
        default=2,
        help="fingertips that must touch the object at every node (default: 2)",
    )
    tree.add_argument(
        "--hold-sample",
        type=int,
        default=200,
        help="states sampled for the 2/4/6 s hold shares and the fresh episode check "
        "(0 = skip both; default: 200)",
    )
    tree.add_argument(
        "--cache", help="cache folder (default: $RXR_BENCH_CACHE or ~/.cache/rxr-bench)"
    )
    tree.add_argument("--record", metavar="FILE.mcap", help="draw the tree's growth to MCAP")
    tree.add_argument("--no-progress", action="store_true", help="no progress bar")
    tree.add_argument("--json", action="store_true", help="print the statistics as JSON")
    tree.set_defaults(handler=cmd_tree)

    resets = sub.add_parser(
        "resets",
        help="reset-source statistics without training: stability and coverage",
        description="For each reset source, build it for an object and task at a budget's "
        "sizes and report the share of (a sample of) its reset states that are stable "
        "(fingertip-only contact with at least three fingertips, holding 2 s), the share "
        "that hold the object for a whole episode under constant setpoints (simulated "
        "afresh), how many distinct states it has, and how much of the orientation space "
        "they cover.",
    )
    resets.add_argument("--object", required=True, help="object name: sphere, cube, ..., U")
    resets.add_argument("--task", default="gait", help="task (default: gait)")
    resets.add_argument("--sources", help="comma-separated reset sources (default: all)")
    resets.add_argument("--simulator", default="mujoco", help="physics backend (default: mujoco)")
    resets.add_argument(
        "--budget", default=DEFAULT_BUDGET, help=f"sizes (default: {DEFAULT_BUDGET})"
    )
    resets.add_argument(
        "--sample", type=int, default=200, help="states checked per source (default: 200)"
    )
    resets.add_argument("--seed", type=int, default=0, help="seed (default: 0)")
    resets.add_argument(
        "--noise",
        default="0.05",
        help="action-noise std(s) of the robustness figure, comma-separated (default: 0.05)",
    )
    resets.add_argument(
        "--eval-set", action="store_true", help="add a row for the budget's evaluation set"
    )
    resets.add_argument("--json", action="store_true", help="print the statistics as JSON")
    resets.set_defaults(handler=cmd_resets)
    sub.add_parser(  # listed here; main() hands its arguments to the target plugin
        "hardware",
        help="set up a real hand: scan, setup, calibrate, reboot (rxr-bench hardware --help)",
        add_help=False,
    )
    from rxr_bench.cli_results import add_parsers

    add_parsers(sub)
    return parser


HARDWARE_TARGET = "dynamixel"
"""The target whose set-up commands ``rxr-bench hardware`` runs unless --target says."""


def cmd_hardware(argv: list[str]) -> int:
    """``rxr-bench hardware [--target NAME] COMMAND ...``: the target plugin's own set-up
    commands (its spec's ``setup`` entry), which parse the rest of the line themselves."""
    target = HARDWARE_TARGET
    if argv[:1] == ["--target"] or (argv and argv[0].startswith("--target=")):
        if argv[0] == "--target":
            if len(argv) < 2:
                raise UsageError("--target needs a hardware target name")
            target, argv = argv[1], argv[2:]
        else:
            target, argv = argv[0].partition("=")[2], argv[1:]
    spec = get_registry().get("hardware_target", target)
    if not spec.setup:
        raise UsageError(f"hardware target '{target}' has no set-up commands")
    return int(spec.load_setup()(list(argv), "rxr-bench hardware"))


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["hardware"]:  # the plugin parses its own arguments
        command, run = "hardware", lambda: cmd_hardware(argv[1:])
    else:
        args = build_parser().parse_args(argv)
        command, run = args.command, lambda: args.handler(args)
    try:
        return int(run())
    except RxrBenchError as exc:
        print(f"rxr-bench {command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"rxr-bench {command}: interrupted", file=sys.stderr)
        return 130


def entry() -> NoReturn:
    sys.exit(main())

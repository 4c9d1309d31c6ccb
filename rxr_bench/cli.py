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

from rxr_bench import SUITE_VERSION, __version__
from rxr_bench.errors import RxrBenchError
from rxr_bench.plugins import get_registry
from rxr_bench.registry import Registry, kind_label
from rxr_bench.resolve import RunRequest, resolve_run
from rxr_bench.specs import SPEC_TYPES


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line and exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _component_rows(registry: Registry) -> dict[str, list[dict[str, object]]]:
    rows: dict[str, list[dict[str, object]]] = {}
    for kind in SPEC_TYPES:
        rows[kind] = [
            {
                "name": entry.spec.name,
                "description": entry.spec.description,
                "version": entry.spec.version,
                "built": entry.spec.built,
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
    request = RunRequest(
        method=args.method,
        task=args.task,
        object=args.object,
        simulator=args.simulator,
        seed=args.seed,
    )
    resolved = resolve_run(get_registry(), request)
    if args.dry_run:
        plan = {"suite_version": SUITE_VERSION, **resolved.as_dict()}
        if args.json:
            print(json.dumps(plan, indent=2))
        else:
            for key, entry in resolved.components().items():
                state = "built" if entry.spec.built else "not built yet"
                print(
                    f"{key:<13} {entry.spec.name} v{entry.spec.version} "
                    f"from {entry.origin.label()} ({state})"
                )
        return 0
    resolved.require_built()
    raise RxrBenchError("the training pipeline is not part of this version of rxr-bench yet")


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
        print(f"  determinism                 {figures['determinism']}")
        print(f"  noisy control               {figures['noisy_control']}")
        print(f"  physics steps/s             {figures['physics_steps_per_s']:.0f}")
        for name, ok in report.passed.items():
            print(f"  {'PASS' if ok else 'FAIL'}  {name}")
    return 0 if report.ok else 1


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="rxr-bench",
        description="Benchmark suite for exploration methods in dexterous in-hand manipulation.",
    )
    parser.add_argument(
        "--version", action="version", version=f"rxr-bench {__version__} (suite {SUITE_VERSION})"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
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
    run.add_argument("--method", required=True, help="method name (see 'rxr-bench plugins')")
    run.add_argument("--task", required=True, help="task name: gait, g2r, reorient, ...")
    run.add_argument("--object", required=True, help="object name: sphere, cube, ..., U")
    run.add_argument("--simulator", default="mujoco", help="physics backend (default: mujoco)")
    run.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    run.add_argument(
        "--dry-run",
        action="store_true",
        help="resolve and validate the components, print the plan, and stop",
    )
    run.add_argument("--json", action="store_true", help="print the result as JSON")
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args))
    except RxrBenchError as exc:
        print(f"rxr-bench {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"rxr-bench {args.command}: interrupted", file=sys.stderr)
        return 130


def entry() -> NoReturn:
    sys.exit(main())

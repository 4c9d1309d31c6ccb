"""Commands that read results: ``evaluate``, ``leaderboard`` and ``plot``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rxr_bench.atomic import write_text
from rxr_bench.plugins import get_registry


def _categories() -> dict[str, str]:
    return {e.spec.name: e.spec.category for e in get_registry().entries("object")}


def _method_order() -> list[str]:
    return [e.spec.name for e in get_registry().entries("method")]


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from rxr_bench.leaderboard import build, collect, render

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


def cmd_evaluate(args: argparse.Namespace) -> int:
    from rxr_bench.runner import Run

    run = Run(Path(args.run), progress=False, log=False)
    evaluation = run.evaluate_checkpoint()
    if args.write:
        run.write_evaluation(evaluation)
    if args.json:
        print(json.dumps(evaluation, indent=2))
    else:
        from rxr_bench.cli import format_evaluation

        print(format_evaluation(evaluation))
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from rxr_bench import plots

    out = Path(args.out)
    if args.what == "curves":
        written = plots.learning_curves(
            [Path(p) for p in args.paths], out, _categories(), _method_order(),
            metric=args.metric, formats=args.formats,
        )  # fmt: skip
    else:
        written = plots.tree_growth([Path(p) for p in args.paths], out, formats=args.formats)
    for path in written:
        print(path)
    return 0


def _formats(text: str) -> tuple[str, ...]:
    formats = tuple(f.strip() for f in text.split(",") if f.strip())
    bad = [f for f in formats if f not in ("png", "svg")]
    if bad or not formats:
        raise argparse.ArgumentTypeError(f"formats must be png and/or svg, got {text!r}")
    return formats


def add_parsers(sub) -> None:
    from rxr_bench.leaderboard import FORMATS

    board = sub.add_parser(
        "leaderboard",
        help="aggregate run directories into leaderboard tables",
        description="One table per task, protocol and metric: rows are objects (grouped easy, "
        "medium, hard), columns methods, each cell the interquartile mean over seeds with its "
        "95%% stratified bootstrap interval and the number of seeds. Runs of different "
        "budgets or versions are never put in one table; incomplete runs are listed apart.",
    )
    board.add_argument(
        "runs", nargs="*", default=["runs"], metavar="RUNS",
        help="run directories or folders holding them (default: runs)",
    )  # fmt: skip
    board.add_argument("--format", default="markdown", choices=FORMATS, help="output format")
    board.add_argument("--budget", help="only runs of this budget")
    board.add_argument(
        "--methods", help="only these methods, as columns in this order (comma-separated; "
        "default: every method, alphabetically)",
    )  # fmt: skip
    board.add_argument("--out", help="write to this file (atomically) instead of stdout")
    board.set_defaults(handler=cmd_leaderboard)

    evaluate = sub.add_parser(
        "evaluate",
        help="evaluate a run's checkpoint with every protocol on the evaluation set",
        description="Load a run directory's checkpoint and evaluate it on the fixed "
        "evaluation set of its task, object, simulator and budget. Deterministic: the same "
        "checkpoint always gives the same numbers.",
    )
    evaluate.add_argument("run", metavar="RUN", help="run directory")
    evaluate.add_argument("--write", action="store_true", help="rewrite its evaluation.json")
    evaluate.add_argument("--json", action="store_true", help="print the evaluation as JSON")
    evaluate.set_defaults(handler=cmd_evaluate)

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
        "--metric", default="mean_return",
        help="curve column for 'curves': mean_return (default), success_rate, ...",
    )  # fmt: skip
    plot.add_argument(
        "--formats", type=_formats, default=("png", "svg"), help="png,svg (default both)"
    )
    plot.set_defaults(handler=cmd_plot)

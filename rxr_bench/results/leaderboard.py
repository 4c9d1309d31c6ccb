"""Leaderboard tables from run directories.

One table per task, protocol and leaderboard metric: rows are objects (grouped easy, medium,
hard, with a stratified "all" row for a category of several objects), columns are methods,
and each cell the interquartile mean over seeds with its 95 % bootstrap interval and the
number of seeds (:mod:`rxr_bench.results.stats`). Each row records the simulator and the commits its
runs came from; each table the budget, suite, evaluation-set and protocol versions.

A table never mixes what is not comparable: runs of different budgets (name or version),
suite, task, protocol or evaluation-set versions in one table, of different object or
simulator versions, engine releases (the ``engine`` an evaluation records) or evaluation
sets in one row, of different component versions in one column, or two runs of one seed in
one cell, are refused with a message naming them. Runs that are incomplete, failed or lack
an evaluation are listed apart, never averaged in.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from rxr_bench.cross_engine import load_engine_results
from rxr_bench.errors import UsageError
from rxr_bench.hardware import load_target_results
from rxr_bench.results.stats import CONFIDENCE, RESAMPLES, bootstrap_ci, difference_ci, iqm
from rxr_bench.simulator import engine_label

LEADERBOARD_VERSION = "2"
REFERENCE = "hold"
"""The reference every method cell is read against: its difference from this method's cell
in the same row (IQM difference, stratified bootstrap interval)."""
VERSUS_NOTE = (
    f"'vs {REFERENCE}': the cell minus the {REFERENCE} reference's in the same row, with the "
    "95 % interval of that difference (an interval above 0: better than holding still)."
)
CATEGORY_ORDER = ("easy", "medium", "hard")
FORMATS = ("markdown", "csv", "html", "json")


@dataclass
class RunRecord:
    """What a leaderboard needs of one run directory."""

    directory: str
    status: str
    config: dict[str, Any]
    evaluation: dict[str, Any] | None
    targets: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Complete hardware-target evaluations stored beside the run, by target."""
    engines: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Complete evaluations on other physics engines stored beside the run, by simulator."""

    @property
    def request(self) -> dict[str, Any]:
        return self.config["request"]

    def component_version(self, key: str) -> str:
        component = self.config.get("components", {}).get(key)
        if not component:
            return "-"
        label = f"{component['name']} v{component['version']}"
        options = self.request.get("task_options") if key == "task" else None
        return f"{label} {json.dumps(options, sort_keys=True)}" if options else label


@dataclass
class Excluded:
    directory: str
    status: str
    reason: str


@dataclass
class Collection:
    runs: list[RunRecord] = field(default_factory=list)
    excluded: list[Excluded] = field(default_factory=list)


def find_run_dirs(paths: list[Path]) -> list[Path]:
    """Run directories (holding ``config.json``) at or below each path, sorted."""
    found: set[Path] = set()
    for path in paths:
        if not path.exists():
            raise UsageError(f"{path} does not exist")
        if (path / "config.json").is_file():
            found.add(path)
        else:
            found.update(p.parent for p in path.rglob("config.json"))
    if not found:
        where = ", ".join(map(str, paths))
        raise UsageError(f"no run directories (with config.json) under {where}")
    return sorted(found)


def _read_json(path: Path) -> Any:
    return json.loads(path.read_text())


def collect(
    paths: list[Path], budget: str | None = None, methods: list[str] | None = None
) -> Collection:
    """The complete runs under ``paths`` (of ``budget`` and ``methods`` when given), and the
    others with the reason they are left out."""
    collection = Collection()
    for directory in find_run_dirs(paths):
        name = directory.as_posix()
        try:
            config = _read_json(directory / "config.json")
            status_path = directory / "status.json"
            status = _read_json(status_path)["status"] if status_path.exists() else "unknown"
        except (OSError, ValueError, KeyError) as exc:
            collection.excluded.append(Excluded(name, "unreadable", str(exc)))
            continue
        if budget is not None and config["budget"]["name"] != budget:
            continue
        if methods is not None and config["request"]["method"] not in methods:
            continue
        evaluation_path = directory / "evaluation.json"
        if status != "complete":
            collection.excluded.append(Excluded(name, status, "run not complete"))
            continue
        if not evaluation_path.exists():
            collection.excluded.append(Excluded(name, status, "no evaluation.json"))
            continue
        evaluation = _read_json(evaluation_path)
        if "protocols" not in evaluation:
            collection.excluded.append(
                Excluded(name, status, "evaluation predates evaluation protocols")
            )
            continue
        targets = load_target_results(directory)
        engines = load_engine_results(directory)
        collection.runs.append(RunRecord(name, status, config, evaluation, targets, engines))
    if methods is not None:
        present = {run.request["method"] for run in collection.runs}
        absent = [m for m in methods if m not in present]
        if absent:
            raise UsageError(f"no complete runs of method {absent[0]!r} under the given RUNS")
    return collection


TARGET_METRICS = ("median_revolutions", "mean_speed")
"""Metrics of the hardware-target tables (the paper's real-hand table)."""
PLAIN_TARGET = "sim"
"""The target the sim-to-real gap is measured against."""


def _frame(runs: list[RunRecord], categories: dict[str, str]) -> pd.DataFrame:
    """One row per run, protocol and leaderboard metric (and per hardware target)."""
    rows = []
    for run in runs:
        request, budget = run.request, run.config["budget"]
        assert run.evaluation is not None
        eval_set = run.evaluation["eval_set"]
        method_versions = " / ".join(
            run.component_version(k) for k in ("method", "reset_source", "pretraining")
        )
        engine = engine_label(run.evaluation.get("engine"))
        if request.get("ppo"):  # trained with --ppo overrides: never the default's column
            method_versions += f" ppo {json.dumps(request['ppo'], sort_keys=True)}"
        common = {
            "run": run.directory,
            "task": request["task"],
            "object": request["object"],
            "category": categories.get(request["object"], "other"),
            "simulator": request["simulator"],
            "seed": int(request["seed"]),
            "budget": budget["name"],
            "budget_version": budget["version"],
            "suite_version": run.config["suite_version"],
            "task_version": run.component_version("task"),
            "object_version": run.component_version("object"),
            "simulator_version": f"{run.component_version('simulator')} ({engine})",
            "commit": str(run.config.get("git_commit", "unknown"))[:12],
        }
        for protocol, result in run.evaluation["protocols"].items():
            for metric in result["leaderboard"]:
                rows.append(
                    {
                        **common,
                        "protocol": protocol,
                        "protocol_version": result["version"],
                        "metric": metric,
                        "lower_is_better": metric in result.get("lower_is_better", []),
                        "value": float(result["metrics"][metric]),
                        "method": request["method"],
                        "method_versions": method_versions,
                        "eval_set_version": eval_set["version"],
                        "eval_set": eval_set["digest"],
                    }
                )
        rows.extend(_target_rows(run, common, method_versions))
        rows.extend(_engine_rows(run, common, method_versions))
    return pd.DataFrame(rows)


ACROSS_ENGINES = "across engines"
"""Suffix of the tables that compare a run's own engine with another's."""


def _engine_rows(run: RunRecord, common: dict[str, Any], method_versions: str) -> list[dict]:
    """Rows of the cross-engine tables ("<protocol> across engines"): the run's own score
    (column M), its score on another engine's version of the evaluation set (M · E) and the
    gap (M · E gap: E's minus the own engine's, seed by seed)."""
    assert run.evaluation is not None
    rows = []
    method = run.request["method"]
    own = run.evaluation
    for engine, other in run.engines.items():
        for protocol, result in other["protocols"].items():
            mine = own["protocols"].get(protocol)
            if mine is None or mine["version"] != result["version"]:
                continue
            eval_sets = (
                f"{common['simulator']} {own['eval_set']['digest']} / "
                f"{engine} {other['eval_set']['digest']}"
            )
            base = {
                **common,
                "protocol": f"{protocol} {ACROSS_ENGINES}",
                "protocol_version": result["version"],
                "eval_set_version": other["eval_set"]["version"],
                "eval_set": eval_sets,
            }
            versions = (
                f"{method_versions} / {engine} v{other.get('simulator_version', '?')} "
                f"({engine_label(other.get('engine'))})"
            )
            # the commit that made each number: the run's, or the engine evaluation's
            theirs = str(other.get("git_commit", "unknown"))[:12]
            for metric in result["leaderboard"]:
                value = float(result["metrics"][metric])
                lower = metric in result.get("lower_is_better", [])
                cells = (
                    (method, float(mine["metrics"][metric]), method_versions, common["commit"]),
                    (f"{method} · {engine}", value, versions, theirs),
                    (f"{method} · {engine} gap", value - float(mine["metrics"][metric]),
                     versions, theirs),
                )  # fmt: skip
                for column, number, column_versions, commit in cells:
                    rows.append({**base, "metric": metric, "lower_is_better": lower,
                                 "value": number, "method": column, "commit": commit,
                                 "method_versions": column_versions})  # fmt: skip
    return rows


def _target_rows(run: RunRecord, common: dict[str, Any], method_versions: str) -> list[dict]:
    """Rows of the hardware-target tables: one column per method and target, and a gap
    column per method and non-plain target (that target's score minus the plain
    simulation's, seed by seed)."""
    rows = []
    method = run.request["method"]
    for target, record in run.targets.items():
        protocol = record["protocol"]
        settings = json.dumps(record["target"].get("options", {}), sort_keys=True)
        base = {
            **common,
            # the commit that made the number: the target evaluation's, not the training's
            "commit": str(record.get("git_commit", "unknown"))[:12],
            "protocol": f"{protocol['name']} on hardware targets",
            "protocol_version": protocol["version"],
            "lower_is_better": False,
            "eval_set_version": "-",
            "eval_set": f"{protocol['trials']} trials of {protocol['trial_seconds']} s",
        }
        versions = f"{method_versions} / {target} v{record['target']['version']} {settings}"
        plain = run.targets.get(PLAIN_TARGET)
        for metric in TARGET_METRICS:
            value = float(record["metrics"][metric])
            column = f"{method} · {target}"
            rows.append({**base, "metric": metric, "value": value, "method": column,
                         "method_versions": versions})  # fmt: skip
            if target != PLAIN_TARGET and plain is not None:
                gap = value - float(plain["metrics"][metric])
                rows.append({**base, "metric": metric, "value": gap,
                             "method": f"{method} · {target} gap",
                             "method_versions": versions})  # fmt: skip
    return rows


def column_order(method_order: list[str], targets: list[str]) -> list[str]:
    """Methods first, then per method its target columns (plain simulation first) and gaps."""
    ranked = sorted(targets, key=lambda t: (t != PLAIN_TARGET, t))
    order = list(method_order)
    for method in method_order:
        order.extend(f"{method} · {t}" for t in ranked)
        order.extend(f"{method} · {t} gap" for t in ranked if t != PLAIN_TARGET)
    return order


def _refuse_mixed(group: pd.DataFrame, columns: tuple[str, ...], where: str) -> None:
    for column in columns:
        values = group[column].unique()
        if len(values) > 1:
            examples = "; ".join(
                f"{column} {value} ({group.loc[group[column] == value, 'run'].iloc[0]})"
                for value in sorted(values)
            )
            label = column.replace("_", " ")
            plural = label if label.endswith("s") else f"{label}s"
            rescore = (
                ", or bring older results a protocol can rescore to its current version "
                "with 'rxr-bench rescore RUNS'"
                if column == "protocol_version"
                else ""
            )
            raise UsageError(
                f"refusing to mix {plural} in {where}: {examples}; select runs of one "
                f"(e.g. --budget NAME or fewer RUNS){rescore}"
            )


def reference_column(column: str) -> str:
    """The ``hold`` column a column is read against: ``hold`` for a method, ``hold · T`` for
    a method's column on hardware target T (gap columns are read against ``hold``'s gap)."""
    _, sep, rest = column.partition(" · ")
    return f"{REFERENCE}{sep}{rest}"


def _versus(strata: list[list[float]], reference: list[list[float]]) -> dict[str, float]:
    difference, low, high = difference_ci(strata, reference)
    return {"difference": difference, "ci_low": low, "ci_high": high}


def _cell(values: list[float], seeds: list[int]) -> dict[str, Any]:
    low, high = bootstrap_ci([values])
    return {"iqm": iqm(values), "ci_low": low, "ci_high": high, "n": len(values),
            "seeds": seeds, "values": values}  # fmt: skip


def build(collection: Collection, categories: dict[str, str],
          method_order: list[str]) -> dict[str, Any]:  # fmt: skip
    """The tables, as plain data (what ``--format json`` prints)."""
    frame = _frame(collection.runs, categories)
    targets = sorted({t for run in collection.runs for t in (*run.targets, *run.engines)})
    method_order = column_order(method_order, targets)
    tables = []
    if not frame.empty:
        frame = frame.sort_values(["task", "protocol", "metric", "run"], kind="stable")
        for (task, protocol, metric), group in frame.groupby(
            ["task", "protocol", "metric"], sort=False
        ):
            tables.append(_table(task, protocol, metric, group, method_order))
    return {
        "leaderboard_version": LEADERBOARD_VERSION,
        "provenance": provenance(collection.runs),
        "statistic": "interquartile mean over seeds",
        "interval": f"{CONFIDENCE:.0%} stratified percentile bootstrap, {RESAMPLES} resamples",
        "tables": tables,
        "excluded": [vars(e) for e in collection.excluded],
    }


def provenance(runs: list[RunRecord]) -> dict[str, Any]:
    """Where and when the runs were made, from their own configs."""

    def values(key: str) -> list[str]:
        return sorted({str(run.config.get(key, "unknown")) for run in runs})

    created = values("created")
    machines = sorted(
        {f"{r.config.get('machine', 'unknown')}, {r.config.get('cpus', '?')} CPUs" for r in runs}
    )
    return {
        "runs": len(runs),
        "created_first": created[0] if created else None,
        "created_last": created[-1] if created else None,
        "machines": machines,
        "python": values("python"),
        "torch": values("torch"),
        "commits": values("git_commit"),
    }


def category_key(category: str) -> int:
    return CATEGORY_ORDER.index(category) if category in CATEGORY_ORDER else len(CATEGORY_ORDER)


def _table(task: str, protocol: str, metric: str, group: pd.DataFrame,
           method_order: list[str]) -> dict[str, Any]:  # fmt: skip
    where = f"one table ({task} / {protocol} / {metric})"
    _refuse_mixed(group, ("budget", "budget_version", "suite_version", "task_version",
                          "protocol_version", "eval_set_version", "lower_is_better"),
                  where)  # fmt: skip
    rank = {name: i for i, name in enumerate(method_order)}
    methods = sorted(group["method"].unique(), key=lambda m: (rank.get(m, len(rank)), m))
    for method, column in group.groupby("method"):
        _refuse_mixed(column, ("method_versions",), f"one column ({where}, method {method})")
    rows = []
    ordered = sorted(
        {(c, o, s) for c, o, s in zip(group["category"], group["object"], group["simulator"],
                                       strict=True)},
        key=lambda k: (category_key(k[0]), k[0], k[1], k[2]),
    )  # fmt: skip
    for category, obj, simulator in ordered:
        row_runs = group[(group["object"] == obj) & (group["simulator"] == simulator)]
        row_where = f"one row ({where}, {obj} on {simulator})"
        _refuse_mixed(row_runs, ("object_version", "simulator_version", "eval_set"), row_where)
        cells = {}
        for method in methods:
            cell_runs = row_runs[row_runs["method"] == method].sort_values("seed")
            if cell_runs.empty:
                continue
            seeds = cell_runs["seed"].tolist()
            if len(set(seeds)) != len(seeds):
                twice = sorted({s for s in seeds if seeds.count(s) > 1})
                runs = ", ".join(cell_runs.loc[cell_runs["seed"].isin(twice), "run"])
                raise UsageError(
                    f"two runs of seed {twice[0]} in one cell ({row_where}, method {method}): "
                    f"{runs}; keep one run per seed"
                )
            cells[method] = _cell(cell_runs["value"].tolist(), seeds)
        for method, cell in cells.items():
            reference = cells.get(reference_column(method))
            if reference is not None and cell is not reference:
                cell["vs_hold"] = _versus([cell["values"]], [reference["values"]])
        rows.append({"category": category, "object": obj, "simulator": simulator,
                     "commits": sorted(row_runs["commit"].unique()), "cells": cells})  # fmt: skip
    rows.extend(_category_rows(group, rows, methods))
    rows.sort(key=lambda r: (category_key(r["category"]), r["category"], r["object"] == "all"))
    first = group.iloc[0]
    return {
        "task": task,
        "protocol": protocol,
        "protocol_version": first["protocol_version"],
        "metric": metric,
        "lower_is_better": bool(first["lower_is_better"]),
        "budget": first["budget"],
        "budget_version": first["budget_version"],
        "suite_version": first["suite_version"],
        "task_version": first["task_version"],
        "eval_set_version": first["eval_set_version"],
        "methods": methods,
        "rows": rows,
    }


def _category_rows(group: pd.DataFrame, rows: list[dict[str, Any]],
                   methods: list[str]) -> list[dict[str, Any]]:  # fmt: skip
    """An "all" row for every category and simulator with two or more objects: the IQM of
    every seed's score of every object, with the stratified interval."""
    extra = []
    keys = sorted({(r["category"], r["simulator"]) for r in rows})
    for category, simulator in keys:
        members = [r for r in rows if r["category"] == category and r["simulator"] == simulator]
        if len(members) < 2:
            continue
        cells = {}
        for method in methods:
            strata = [r["cells"][method]["values"] for r in members if method in r["cells"]]
            if len(strata) != len(members):
                continue  # a method missing an object gets no category score
            pooled = [v for s in strata for v in s]
            low, high = bootstrap_ci(strata)
            cells[method] = {"iqm": iqm(pooled), "ci_low": low, "ci_high": high,
                             "n": len(pooled), "objects": len(strata)}  # fmt: skip
            reference = reference_column(method)
            held = [r["cells"][reference]["values"] for r in members if reference in r["cells"]]
            if method != reference and len(held) == len(members):
                cells[method]["vs_hold"] = _versus(strata, held)
        commits = sorted({c for r in members for c in r["commits"]})
        extra.append({"category": category, "object": "all", "simulator": simulator,
                      "commits": commits, "cells": cells})  # fmt: skip
    return extra


# -- formatting ----------------------------------------------------------------------------
def _number(value: float) -> str:
    return "nan" if math.isnan(value) else f"{value:.2f}"


def cell_text(cell: dict[str, Any] | None) -> str:
    if cell is None:
        return "-"
    interval = (
        ""
        if math.isnan(cell["ci_low"])
        else f" [{_number(cell['ci_low'])}, {_number(cell['ci_high'])}]"
    )
    text = f"{_number(cell['iqm'])}{interval} (n={cell['n']})"
    versus = cell.get("vs_hold")
    if versus is not None:
        span = (
            ""
            if math.isnan(versus["ci_low"])
            else f" [{versus['ci_low']:+.2f}, {versus['ci_high']:+.2f}]"
        )
        text += f"; vs {REFERENCE} {versus['difference']:+.2f}{span}"
    return text


def _rows_as_text(table: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    header = ["category", "object", "simulator", *table["methods"], "commit"]
    body = []
    for row in table["rows"]:
        cells = [cell_text(row["cells"].get(m)) for m in table["methods"]]
        commits = ", ".join(c[:7] for c in row["commits"])
        body.append([row["category"], row["object"], row["simulator"], *cells, commits])
    return header, body


def _title(table: dict[str, Any]) -> str:
    return f"{table['task']} · {table['protocol']} · {table['metric']}"


def _subtitle(table: dict[str, Any]) -> str:
    starts = (
        f"evaluation set v{table['eval_set_version']}"
        if table["eval_set_version"] != "-"
        else "trials from the start grasp"
    )
    return (
        f"budget {table['budget']} v{table['budget_version']} · suite v{table['suite_version']}"
        f" · task {table['task_version']} · protocol {table['protocol']} "
        f"v{table['protocol_version']} · {starts}"
    )


def to_markdown(data: dict[str, Any]) -> str:
    out = []
    for table in data["tables"]:
        header, body = _rows_as_text(table)
        out.append(f"### {_title(table)}\n")
        out.append(f"{_subtitle(table)}\n")
        out.append("| " + " | ".join(header) + " |")
        out.append("|" + "|".join("---" for _ in header) + "|")
        out.extend("| " + " | ".join(row) + " |" for row in body)
        out.append("")
    if not data["tables"]:
        out.append("No complete runs with an evaluation.\n")
    out.append(f"Cells: {data['statistic']}, [{data['interval']}] (n = seeds); {VERSUS_NOTE}\n")
    made = data["provenance"]
    if made["runs"]:
        out.append(
            f"From {made['runs']} complete run{'s' if made['runs'] != 1 else ''} created "
            f"{made['created_first']} to "
            f"{made['created_last']} on {'; '.join(made['machines'])}; Python "
            f"{', '.join(made['python'])}, torch {', '.join(made['torch'])}; commits "
            f"{', '.join(c[:12] for c in made['commits'])}.\n"
        )
    if data["excluded"]:
        out.append("Not included:\n")
        out.extend(f"- `{e['directory']}`: {e['status']} ({e['reason']})" for e in data["excluded"])
        out.append("")
    return "\n".join(out)


def to_csv(data: dict[str, Any]) -> str:
    buffer = io.StringIO()
    columns = ["task", "protocol", "metric", "budget", "budget_version", "suite_version",
               "category", "object", "simulator", "method", "iqm", "ci_low", "ci_high", "n",
               "vs_hold", "vs_hold_low", "vs_hold_high", "commits"]  # fmt: skip
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for table in data["tables"]:
        for row in table["rows"]:
            for method, cell in row["cells"].items():
                writer.writerow({**{k: table[k] for k in columns[:6]},
                                 "category": row["category"], "object": row["object"],
                                 "simulator": row["simulator"], "method": method,
                                 "iqm": repr(cell["iqm"]), "ci_low": repr(cell["ci_low"]),
                                 "ci_high": repr(cell["ci_high"]), "n": cell["n"],
                                 **_versus_fields(cell),
                                 "commits": " ".join(row["commits"])})  # fmt: skip
    return buffer.getvalue()


def _versus_fields(cell: dict[str, Any]) -> dict[str, str]:
    versus = cell.get("vs_hold")
    if versus is None:
        return {"vs_hold": "", "vs_hold_low": "", "vs_hold_high": ""}
    return {"vs_hold": repr(versus["difference"]), "vs_hold_low": repr(versus["ci_low"]),
            "vs_hold_high": repr(versus["ci_high"])}  # fmt: skip


def to_html(data: dict[str, Any]) -> str:
    parts = ["<!doctype html>", '<meta charset="utf-8">', "<title>rxr-bench leaderboard</title>"]
    for table in data["tables"]:
        header, body = _rows_as_text(table)
        frame = pd.DataFrame(body, columns=header)
        parts.append(f"<h3>{_title(table)}</h3>\n<p>{_subtitle(table)}</p>")
        parts.append(frame.to_html(index=False, escape=True))
    parts.append(
        f"<p>Cells: {data['statistic']}, [{data['interval']}] (n = seeds); {VERSUS_NOTE}</p>"
    )
    if data["excluded"]:
        items = "".join(
            f"<li><code>{e['directory']}</code>: {e['status']} ({e['reason']})</li>"
            for e in data["excluded"]
        )
        parts.append(f"<p>Not included:</p><ul>{items}</ul>")
    return "\n".join(parts) + "\n"


def to_json(data: dict[str, Any]) -> str:
    return json.dumps(data, indent=2, sort_keys=False, allow_nan=True) + "\n"


def render(data: dict[str, Any], fmt: str) -> str:
    renderers = {"markdown": to_markdown, "csv": to_csv, "html": to_html, "json": to_json}
    if fmt not in renderers:
        raise UsageError(f"unknown format {fmt!r}; valid: {', '.join(FORMATS)}")
    return renderers[fmt](data)

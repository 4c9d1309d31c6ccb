"""The paper's figures, drawn from stored results (matplotlib, Agg backend, PNG and SVG).

- learning curves: a curve column (return by default) against environment steps, one panel
  per object category, one line per method: the mean over every seed of every object in the
  category, with a 95 % t-interval band over those curves (curves are interpolated onto a
  common step grid up to the shortest curve's end);
- tree growth: the maximum accumulated z rotation against expansions attempted (log x), one
  line per K_max (trees of one K_max are averaged on a common grid).

Curves come from complete runs only, of one budget per figure, as in the leaderboards.
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from rxr_bench.errors import UsageError
from rxr_bench.results.leaderboard import category_key, collect
from rxr_bench.tree.cache import statistics
from rxr_bench.tree.store import TreeStore

GRID_POINTS = 100


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams["svg.hashsalt"] = "rxr-bench"  # stable SVG ids
    plt.rcParams["svg.fonttype"] = "none"  # text stays text in SVG
    return plt


def _save(fig, out: Path, stem: str, formats: tuple[str, ...]) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in formats:
        path = out / f"{stem}.{fmt}"
        metadata = {"Date": None} if fmt == "svg" else {"Software": None}
        fig.savefig(path, format=fmt, dpi=120, bbox_inches="tight", metadata=metadata)
        written.append(path)
    return written


def _band(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mean = curves.mean(axis=0)
    if len(curves) < 2:
        return mean, mean, mean
    half = stats.t.ppf(0.975, len(curves) - 1) * stats.sem(curves, axis=0)
    return mean, mean - half, mean + half


def _read_curve(directory: Path, metric: str) -> tuple[np.ndarray, np.ndarray]:
    with (directory / "curve.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    if rows and metric not in rows[0]:
        valid = ", ".join(k for k in rows[0] if k != "steps")
        raise UsageError(f"unknown curve column {metric!r}; valid: {valid}")
    steps = np.array([float(r["steps"]) for r in rows])
    values = np.array([float(r[metric]) if r[metric] != "" else np.nan for r in rows])
    keep = np.isfinite(values)
    return steps[keep], values[keep]


@dataclass
class CurveLine:
    """One plotted line of a learning-curve panel: the mean over ``n`` curves on ``grid``,
    and its 95 % t-interval band."""

    method: str
    n: int
    grid: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray


def curve_lines(
    paths: list[Path], categories: dict[str, str], method_order: list[str], metric: str
) -> dict[tuple[str, str, str], dict[str, list[CurveLine]]]:
    """What the learning-curve figures plot: per (task, simulator, budget) figure, per
    category panel (in panel order), its lines (in method order)."""
    collection = collect(paths)
    if not collection.runs:
        raise UsageError("no complete runs to plot")
    groups: dict[tuple[str, str, str], list] = defaultdict(list)
    for run in collection.runs:
        request, budget = run.request, run.config["budget"]
        key = (request["task"], request["simulator"], f"{budget['name']} v{budget['version']}")
        groups[key].append(run)
    rank = {name: i for i, name in enumerate(method_order)}
    figures: dict[tuple[str, str, str], dict[str, list[CurveLine]]] = {}
    for key, runs in sorted(groups.items()):
        by_panel: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
        for run in runs:
            category = categories.get(run.request["object"], "other")
            by_panel[category][run.request["method"]].append(
                _read_curve(Path(run.directory), metric)
            )
        panels: dict[str, list[CurveLine]] = {}
        for category in sorted(by_panel, key=lambda c: (category_key(c), c)):
            lines = []
            for method in sorted(by_panel[category], key=lambda m: (rank.get(m, len(rank)), m)):
                curves = [c for c in by_panel[category][method] if len(c[0]) > 0]
                if not curves:
                    continue
                end = min(c[0][-1] for c in curves)
                grid = np.linspace(0.0, end, GRID_POINTS)
                values = np.array([np.interp(grid, s, v) for s, v in curves])
                lines.append(CurveLine(method, len(curves), grid, *_band(values)))
            panels[category] = lines
        figures[key] = panels
    return figures


def learning_curves(
    paths: list[Path],
    out: Path,
    categories: dict[str, str],
    method_order: list[str],
    metric: str = "mean_return",
    formats: tuple[str, ...] = ("png", "svg"),
) -> list[Path]:
    """Draw :func:`curve_lines`, one figure per task, simulator and budget."""
    figures = curve_lines(paths, categories, method_order, metric)
    plt = _pyplot()
    from matplotlib.ticker import EngFormatter

    written = []
    for (task, simulator, budget), panels in figures.items():
        fig, axes = plt.subplots(
            1, len(panels), figsize=(4.2 * len(panels), 3.6), squeeze=False, layout="constrained"
        )
        for ax, (category, lines) in zip(axes[0], panels.items(), strict=True):
            for line in lines:
                (drawn,) = ax.plot(line.grid, line.mean, label=f"{line.method} (n={line.n})")
                ax.fill_between(line.grid, line.low, line.high, color=drawn.get_color(),
                                alpha=0.2, lw=0)  # fmt: skip
            ax.set_title(f"{category} objects")
            ax.set_xlabel("environment steps")
            ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 250k, not 250000
            ax.set_ylabel(metric.replace("_", " "))
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        fig.suptitle(f"{task} on {simulator}, budget {budget}")
        stem = f"curves-{task}-{simulator}-{budget.split()[0]}-{metric}"
        written += _save(fig, out, stem, formats)
        plt.close(fig)
    return written


def _tree_files(paths: list[Path]) -> list[Path]:
    found: set[Path] = set()
    for path in paths:
        if not path.exists():
            raise UsageError(f"{path} does not exist")
        if path.is_file() and path.suffix == ".npz":
            found.add(path)
        elif (path / "tree.json").is_file():
            found.add(Path(json.loads((path / "tree.json").read_text())["path"]))
        elif path.is_dir():
            found.update(path.rglob("*.npz"))
    if not found:
        raise UsageError("no trees (.npz files, folders of them, or runs with tree.json) given")
    return sorted(found)


def _load_tree(npz: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    store = TreeStore(npz.parent.parent)
    if store.root != npz.parent:
        raise UsageError(f"{npz} is not in a tree store folder (<root>/trees/<key>.npz)")
    loaded = store.load(npz.stem)
    if loaded is None:
        raise UsageError(f"{npz} is not a readable tree (missing metadata or corrupt)")
    tree, _, record = loaded
    return statistics(tree), record["identity"]


def growth_lines(
    paths: list[Path],
) -> dict[tuple[str, str, str], dict[int, tuple[np.ndarray, np.ndarray, int]]]:
    """What the tree-growth figures plot: per (object, simulator, space), per K_max, the
    expansions grid, the mean running maximum rotation over the trees on it, and how many
    trees."""
    by_group: dict[tuple[str, str, str], dict[int, list]] = defaultdict(lambda: defaultdict(list))
    for npz in _tree_files(paths):
        stats_, identity = _load_tree(npz)
        group = (identity["object"]["name"], identity["simulator"], identity["params"]["space"])
        by_group[group][int(identity["params"]["kmax"])].append(stats_["history"])
    lines: dict[tuple[str, str, str], dict[int, tuple[np.ndarray, np.ndarray, int]]] = {}
    for group, by_kmax in sorted(by_group.items()):
        lines[group] = {}
        for kmax in sorted(by_kmax):
            histories = by_kmax[kmax]
            end = min(h["expansions"][-1] for h in histories)
            if end < 1:
                continue
            grid = np.unique(np.geomspace(1, end, GRID_POINTS).round())
            values = np.array(
                [np.interp(grid, h["expansions"], h["max_rotation_z"]) for h in histories]
            )
            lines[group][kmax] = (grid, values.mean(axis=0), len(histories))
    return lines


def tree_growth(
    paths: list[Path], out: Path, formats: tuple[str, ...] = ("png", "svg")
) -> list[Path]:
    """Draw :func:`growth_lines`, one figure per object, simulator and space."""
    plt = _pyplot()
    written = []
    for (obj, simulator, space), by_kmax in growth_lines(paths).items():
        fig, ax = plt.subplots(figsize=(5.0, 3.6))
        for kmax, (grid, mean, count) in by_kmax.items():
            ax.plot(grid, mean, label=f"K_max = {kmax} ({count} trees)")
        ax.set_xscale("log")
        ax.set_xlabel("expansions attempted")
        ax.set_ylabel("max z rotation (rad)")
        ax.set_title(f"G-RRT growth: {obj} on {simulator} ({space} space)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        written += _save(fig, out, f"tree-{obj}-{simulator}-{space}", formats)
        plt.close(fig)
    return written

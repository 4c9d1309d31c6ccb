"""``rxr-bench plot`` draws learning curves from stored runs and tree growth from cached
trees (real trees, grown on MuJoCo)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from rxr_bench.build import build_simulator
from rxr_bench.cli import main
from rxr_bench.plugins import get_registry
from rxr_bench.results.plots import curve_lines, growth_lines
from rxr_bench.tree.cache import grow_or_load
from rxr_bench.tree.grrt import TreeParams
from rxr_bench.tree.store import TreeStore
from tests.planted import planted

PNG = b"\x89PNG\r\n\x1a\n"


def test_learning_curves_from_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    planted(tmp_path / "runs")
    assert main(["plot", "curves", str(tmp_path / "runs"), "--out", str(tmp_path / "fig")]) == 0
    written = capsys.readouterr().out.split()
    stem = tmp_path / "fig" / "curves-gait-mujoco-mini-mean_return"
    assert written == [f"{stem}.png", f"{stem}.svg"]
    assert Path(f"{stem}.png").read_bytes().startswith(PNG)
    svg = Path(f"{stem}.svg").read_text()
    for text in ("easy objects", "hard objects", "rxr (n=10)", "fi (n=10)", "rxr (n=5)"):
        assert text in svg, text  # one panel per category, a line per method, seeds counted


def test_the_curves_plot_the_mean_and_t_band_of_the_seeds_curves(tmp_path: Path) -> None:
    """Planted curves are linear (return = value x steps / 1000), so every plotted point has
    a closed form: the mean of the category's values, and its t-interval, times the step."""
    values = planted(tmp_path / "runs")
    categories = {"cube": "easy", "sphere": "easy", "U": "hard"}
    figures = curve_lines([tmp_path / "runs"], categories, ["rxr", "fi"], "mean_return")
    assert list(figures) == [("gait", "mujoco", "mini v1")]
    panels = figures["gait", "mujoco", "mini v1"]
    assert list(panels) == ["easy", "hard"]
    for category, lines in panels.items():
        assert [line.method for line in lines] == ["rxr", "fi"]
        for line in lines:
            scores = np.concatenate(
                [values[line.method, o] for o, c in categories.items() if c == category]
            )
            assert line.n == len(scores)
            scale = line.grid / 1000.0
            half = stats.t.ppf(0.975, len(scores) - 1) * scores.std(ddof=1) / np.sqrt(len(scores))
            np.testing.assert_allclose(line.mean, scores.mean() * scale, atol=1e-9)
            np.testing.assert_allclose(line.high - line.mean, half * scale, atol=1e-9)
            np.testing.assert_allclose(line.mean - line.low, half * scale, atol=1e-9)
            assert line.grid[0] == 0.0 and line.grid[-1] == 1000.0


def test_unknown_curve_column_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    planted(tmp_path / "runs")
    code = main(["plot", "curves", str(tmp_path / "runs"), "--out", str(tmp_path), "--metric",
                 "speed"])  # fmt: skip
    assert code == 2 and "unknown curve column 'speed'" in capsys.readouterr().err


def test_tree_growth_one_line_per_kmax(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = TreeStore(tmp_path / "cache")
    sim = build_simulator(get_registry(), "mujoco", "cube")
    try:
        for kmax in (1, 4):
            grow_or_load(sim, TreeParams(kmax=kmax), 12, store)
    finally:
        sim.close()
    out = tmp_path / "fig"
    assert main(["plot", "tree", str(tmp_path / "cache"), "--out", str(out), "--formats",
                 "svg"]) == 0  # fmt: skip
    svg = (out / "tree-cube-mujoco-gait.svg").read_text()
    assert "K_max = 1 (1 trees)" in svg and "K_max = 4 (1 trees)" in svg
    # The plotted line is the tree's running maximum rotation against its expansions.
    lines = growth_lines([tmp_path / "cache"])[("cube", "mujoco", "gait")]
    assert sorted(lines) == [1, 4]
    sim = build_simulator(get_registry(), "mujoco", "cube")
    try:
        for kmax, (grid, mean, count) in lines.items():
            tree = grow_or_load(sim, TreeParams(kmax=kmax), 12, store).tree  # from the cache
            running = np.maximum.accumulate(tree.rotation_z)
            assert count == 1 and grid[-1] == tree.attempts[-1]
            np.testing.assert_allclose(mean, np.interp(grid, tree.attempts, running))
    finally:
        sim.close()
    assert not (out / "tree-cube-mujoco-gait.png").exists()
    capsys.readouterr()
    assert main(["plot", "tree", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err

"""``rxr-bench plot`` draws learning curves from stored runs and tree growth from cached
trees (real trees, grown on MuJoCo)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rxr_bench.build import build_simulator
from rxr_bench.cli import main
from rxr_bench.plugins import get_registry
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
    assert not (out / "tree-cube-mujoco-gait.png").exists()
    capsys.readouterr()
    assert main(["plot", "tree", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err

"""``rxr-bench compare``: planted regressions fail, planted improvements pass, and runs of
another budget are refused."""

from __future__ import annotations

from pathlib import Path

import pytest

from rxr_bench.cli import main
from tests.planted import plant_run, planted


@pytest.fixture
def baseline(tmp_path: Path) -> tuple[Path, dict]:
    values = planted(tmp_path / "base")
    path = tmp_path / "baseline.json"
    assert main(["leaderboard", str(tmp_path / "base"), "--format", "json", "--out",
                 str(path)]) == 0  # fmt: skip
    return path, values


def _plant_shifted(root: Path, values: dict, shift: dict[tuple[str, str], float]) -> None:
    for (method, obj), scores in values.items():
        for seed, score in enumerate(scores):
            plant_run(root, method, obj, seed, score + shift.get((method, obj), 0.0))


def test_a_planted_regression_fails(tmp_path: Path, baseline, capsys) -> None:
    path, values = baseline
    _plant_shifted(tmp_path / "new", values, {("rxr", "U"): -6.0})
    capsys.readouterr()
    assert main(["compare", str(tmp_path / "new"), "--baseline", str(path)]) == 1
    out = capsys.readouterr().out
    regressions = [line for line in out.splitlines() if "REGRESSION" in line]
    # U's mean return, and its median revolutions and speed (planted from the same values)
    assert len(regressions) == 3 and all("| U | mujoco | rxr |" in line for line in regressions)
    assert "24 cells compared: 3 regressions, 0 improvements." in out


def test_a_planted_improvement_and_noise_within_the_interval_pass(
    tmp_path: Path, baseline, capsys
) -> None:
    path, values = baseline
    _plant_shifted(tmp_path / "new", values, {("fi", "cube"): 8.0, ("rxr", "sphere"): 0.01})
    capsys.readouterr()
    assert main(["compare", str(tmp_path / "new"), "--baseline", str(path)]) == 0
    out = capsys.readouterr().out
    assert "| returns | mean_return | cube | mujoco | fi |" in out
    improved = [line for line in out.splitlines() if line.endswith("| improvement |")]
    assert any("| mean_return | cube | mujoco | fi |" in line for line in improved)
    assert not any("| sphere | mujoco | rxr |" in line for line in improved)
    assert "0 regressions" in out


def test_another_budget_is_refused(tmp_path: Path, baseline, capsys) -> None:
    path, _ = baseline
    plant_run(tmp_path / "new", "rxr", "cube", 0, 1.0, budget="smoke")
    capsys.readouterr()
    assert main(["compare", str(tmp_path / "new"), "--baseline", str(path)]) == 2
    assert "refusing to compare" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text("[]")
    assert main(["compare", str(tmp_path / "new"), "--baseline", str(tmp_path / "bad.json")]) == 2
    assert "is not a leaderboard JSON" in capsys.readouterr().err

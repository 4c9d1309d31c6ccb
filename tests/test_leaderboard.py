"""Leaderboards from runs with planted metrics: every number checked against a direct
computation, mixing refused, incomplete runs listed apart, every format well formed."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from rxr_bench.cli import main
from rxr_bench.results.stats import bootstrap_ci, iqm
from tests.planted import plant_run, planted


def board(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(["leaderboard", *args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def direct_percentile_bootstrap(strata: list[list[float]], resamples: int = 20_000) -> tuple:
    """An independent stratified percentile bootstrap of the pooled IQM, in plain numpy."""
    rng = np.random.default_rng(123)
    draws = [np.asarray(s)[rng.integers(0, len(s), (resamples, len(s)))] for s in strata]
    pooled = np.concatenate(draws, axis=1)
    return tuple(np.percentile([plain_iqm(row) for row in pooled], [2.5, 97.5]))


def plain_iqm(values: np.ndarray) -> float:
    """The interquartile mean by its definition: the mean of the middle half (a quarter of
    the values, rounded down, cut from each end), in plain numpy."""
    ordered = np.sort(np.asarray(values, dtype=float))
    cut = len(ordered) // 4
    return float(ordered[cut : len(ordered) - cut].mean())


def test_every_number_matches_a_direct_computation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    values = planted(tmp_path)
    code, out, _ = board(capsys, str(tmp_path), "--format", "json")
    assert code == 0
    assert json.loads(out)["tables"][0]["methods"] == ["fi", "rxr"]  # default: alphabetical
    code, out, _ = board(capsys, str(tmp_path), "--format", "json", "--methods", "rxr,fi")
    data = json.loads(out)
    table = next(t for t in data["tables"] if t["metric"] == "mean_return")
    assert table["methods"] == ["rxr", "fi"]  # as asked
    assert [(r["category"], r["object"]) for r in table["rows"]] == [
        ("easy", "cube"), ("easy", "sphere"), ("easy", "all"), ("hard", "U")
    ]  # fmt: skip
    checked = 0
    for row in table["rows"]:
        for method, cell in row["cells"].items():
            if row["object"] == "all":
                strata = [values[(method, o)] for o in ("cube", "sphere")]
            else:
                strata = [values[(method, row["object"])]]
            pooled = np.concatenate(strata)
            assert cell["iqm"] == pytest.approx(plain_iqm(pooled), abs=1e-12)
            assert cell["n"] == len(pooled)
            # the interval agrees with an independent bootstrap up to resampling noise
            low, high = direct_percentile_bootstrap(strata)
            spread = pooled.max() - pooled.min()
            assert abs(cell["ci_low"] - low) < 0.08 * spread
            assert abs(cell["ci_high"] - high) < 0.08 * spread
            assert cell["ci_low"] <= cell["iqm"] <= cell["ci_high"]
            checked += 1
    assert checked == 8
    # the markdown shows the same numbers, two decimals
    code, markdown, _ = board(capsys, str(tmp_path))
    cube = table["rows"][0]["cells"]["rxr"]
    expected = f"{cube['iqm']:.2f} [{cube['ci_low']:.2f}, {cube['ci_high']:.2f}] (n=5)"
    assert expected in markdown


def test_iqm_and_interval_on_known_values() -> None:
    assert iqm([1, 2, 3, 4, 100, 6, 7, 8]) == pytest.approx(np.mean([3, 4, 6, 7]))
    assert iqm([1.0, 2.0, 9.0]) == pytest.approx(4.0)  # three seeds: nothing trimmed
    assert bootstrap_ci([[2.0, 2.0, 2.0]]) == (2.0, 2.0)
    # equal scores whose mean rounds off them: the interval is the cell's own IQM, bit for bit
    same = [-2.1549948107055755e-05] * 3
    assert bootstrap_ci([same]) == (iqm(same), iqm(same))
    assert all(np.isnan(bootstrap_ci([[1.0]])))  # one seed: no interval


def test_markdown_is_well_formed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    planted(tmp_path)
    code, out, _ = board(capsys, str(tmp_path))
    assert code == 0
    tables = [block for block in out.split("### ")[1:]]
    assert len(tables) == 3  # returns/mean_return, revolutions/median_revolutions, mean_speed
    for block in tables:
        lines = [line for line in block.splitlines() if line.startswith("|")]
        widths = {line.count("|") for line in lines}
        assert len(widths) == 1, block
        assert set(lines[1].strip("|").split("|")) == {"---"}
        assert len(lines) == 2 + 4


def test_csv_html_and_json_formats(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    planted(tmp_path)
    _, out, _ = board(capsys, str(tmp_path), "--format", "csv")
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) == 3 * 4 * 2  # tables x rows x methods
    assert {r["method"] for r in rows} == {"rxr", "fi"}
    _, out, _ = board(capsys, str(tmp_path), "--format", "html")
    assert out.count("<table") == 3 and "cube" in out
    out_file = tmp_path / "board.json"
    code, _, err = board(capsys, str(tmp_path), "--format", "json", "--out", str(out_file))
    assert code == 0 and "wrote" in err
    assert json.loads(out_file.read_text())["leaderboard_version"] == "2"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"budget": "smoke"}, "refusing to mix budgets"),
        ({"budget_version": "2"}, "refusing to mix budget versions"),
        ({"suite": "0.2"}, "refusing to mix suite versions"),
        ({"eval_digest": "other"}, "refusing to mix eval sets"),
        ({"ppo": {"gamma": 0.9}}, "refusing to mix method versions in one column"),
        ({"engine": "4.2.0"}, "refusing to mix simulator versions in one row"),
    ],
)
def test_mixing_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change: dict, message: str
) -> None:
    planted(tmp_path / "a")
    odd = plant_run(tmp_path / "b", "rxr", "cube", 9, 1.0, **change)
    code, out, err = board(capsys, str(tmp_path))
    assert code == 2 and out == ""
    assert message in err and str(odd) in err
    assert len(err.strip().splitlines()) == 1


def test_budget_filter_separates_what_would_mix(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    planted(tmp_path)
    plant_run(tmp_path, "rxr", "cube", 9, 1.0, budget="smoke")
    code, out, _ = board(capsys, str(tmp_path), "--budget", "mini")
    assert code == 0 and "budget mini v1" in out and "(n=5)" in out


def test_a_seed_twice_in_a_cell_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    planted(tmp_path / "a")
    plant_run(tmp_path / "b", "rxr", "cube", 0, 3.0)
    code, _, err = board(capsys, str(tmp_path))
    assert code == 2 and "two runs of seed 0" in err


def test_incomplete_and_failed_runs_are_listed_apart(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    values = planted(tmp_path)
    running = plant_run(tmp_path, "rxr", "cube", 7, 1e6, status="running")
    failed = plant_run(tmp_path, "fi", "U", 8, -1e6, status="failed")
    _, out, _ = board(capsys, str(tmp_path), "--format", "json")
    data = json.loads(out)
    excluded = {e["directory"]: e["status"] for e in data["excluded"]}
    assert excluded == {running.as_posix(): "running", failed.as_posix(): "failed"}
    cube = data["tables"][0]["rows"][0]["cells"]["rxr"]
    assert cube["n"] == 5 and cube["iqm"] == pytest.approx(iqm(values[("rxr", "cube")]))
    _, markdown, _ = board(capsys, str(tmp_path))
    assert "Not included:" in markdown and f"`{running.as_posix()}`: running" in markdown


def test_bad_input_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = board(capsys, str(tmp_path / "missing"))
    assert code == 2 and "does not exist" in err
    (tmp_path / "empty").mkdir()
    code, _, err = board(capsys, str(tmp_path / "empty"))
    assert code == 2 and "no run directories" in err
    planted(tmp_path / "runs")
    code, _, err = board(capsys, str(tmp_path / "runs"), "--methods", "rxr,sgs")
    assert code == 2 and "no complete runs of method 'sgs'" in err
    with pytest.raises(SystemExit) as exit_info:
        main(["leaderboard", str(tmp_path), "--format", "xml"])
    assert exit_info.value.code == 2


def test_the_command_line_offers_every_leaderboard_format() -> None:
    from rxr_bench.cli_results import LEADERBOARD_FORMATS
    from rxr_bench.results.leaderboard import FORMATS

    assert LEADERBOARD_FORMATS == FORMATS


def test_each_cell_is_read_against_hold_with_the_interval_of_the_difference(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """With hold runs beside the methods, every other cell carries its IQM difference from
    hold's cell in the same row and that difference's 95 % interval, which agrees with an
    independent two-sample bootstrap; a method planted above hold has an interval above 0,
    one planted level with it an interval across 0."""
    rng = np.random.default_rng(11)
    planted_values = {
        "hold": [2.0, 2.0, 2.0],
        "better": (6.0 + rng.normal(0, 0.5, 3)).round(3).tolist(),
        "same": [1.0, 2.4, 3.1],
    }
    for method, scores in planted_values.items():
        for seed, score in enumerate(scores):
            plant_run(tmp_path, method, "cube", seed, score)
    code, out, _ = board(capsys, str(tmp_path), "--format", "json")
    assert code == 0
    table = next(t for t in json.loads(out)["tables"] if t["metric"] == "mean_return")
    cells = table["rows"][0]["cells"]
    assert "vs_hold" not in cells["hold"]
    for method in ("better", "same"):
        versus = cells[method]["vs_hold"]
        assert versus["difference"] == pytest.approx(iqm(planted_values[method]) - 2.0)
        rng = np.random.default_rng(5)
        ours = np.asarray(planted_values[method])[rng.integers(0, 3, (20_000, 3))]
        direct = np.percentile(stats.trim_mean(ours, 0.25, axis=1) - 2.0, [2.5, 97.5])
        assert versus["ci_low"] == pytest.approx(direct[0], abs=0.15)
        assert versus["ci_high"] == pytest.approx(direct[1], abs=0.15)
    assert cells["better"]["vs_hold"]["ci_low"] > 0
    assert cells["same"]["vs_hold"]["ci_low"] < 0 < cells["same"]["vs_hold"]["ci_high"]
    code, markdown, _ = board(capsys, str(tmp_path))
    better = cells["better"]["vs_hold"]
    assert f"vs hold {better['difference']:+.2f} [{better['ci_low']:+.2f}, " in markdown
    code, text, _ = board(capsys, str(tmp_path), "--format", "csv")
    rows = list(csv.DictReader(io.StringIO(text)))
    row = next(r for r in rows if r["method"] == "better" and r["metric"] == "mean_return")
    assert float(row["vs_hold"]) == pytest.approx(better["difference"])

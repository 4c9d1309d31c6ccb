"""``rxr-bench sweep``: a smoke grid on both engines (a real local Ray), kill and rerun, and a
planted crashing cell that is reported while every other cell completes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from rxr_bench.budgets import get_budget
from rxr_bench.cli import main
from rxr_bench.sweep import SweepSpec, _status, cell_command, parse_seeds, recorded_budget
from tests.conftest import PACKAGES, SCRIPTS, pip_install_target


@pytest.fixture(scope="module")
def cache(suite_cache: Path) -> Path:
    return suite_cache


@pytest.fixture
def env(cache: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    monkeypatch.setenv("RXR_BENCH_CACHE", str(cache))
    return {**os.environ, "RXR_BENCH_CACHE": str(cache)}


def _sweep(out: Path, *extra: str, methods: str = "fi,er", objects: str = "cube,sphere",
           seeds: str = "0-1") -> list[str]:  # fmt: skip
    return ["sweep", "--methods", methods, "--tasks", "gait", "--objects", objects,
            "--seeds", seeds, "--budget", "smoke", "--out", str(out), "--no-progress",
            *extra]  # fmt: skip


SMALLER = ("--set", "train_steps=1024", "--set", "eval_episodes=4", "--set", "trial_seconds=3")
"""The sweeps' budget: smoke with fewer training steps, evaluation episodes and trial seconds
(its runs' directories end in smoke+custom); what these tests check is the sweep, not the
runs."""


def _tables(path: Path, capsys: pytest.CaptureFixture[str]) -> list[dict]:
    capsys.readouterr()
    assert main(["leaderboard", str(path), "--format", "json"]) == 0
    return json.loads(capsys.readouterr().out)["tables"]


def test_seed_ranges() -> None:
    assert parse_seeds("0-4") == (0, 1, 2, 3, 4)
    assert parse_seeds("0,2,5-6,2") == (0, 2, 5, 6)


def test_a_grid_on_both_engines_gives_the_same_leaderboard(
    tmp_path: Path, env, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("ray")
    assert main(_sweep(tmp_path / "local", "--workers", "2", *SMALLER, seeds="0")) == 0
    local = json.loads((tmp_path / "local" / "sweep.json").read_text())
    assert [c["status"] for c in local["finished"]] == ["complete"] * 4
    # Ray (a real local instance) on part of the grid, kept short for CI: its cells must
    # match the local ones exactly.
    assert main(_sweep(tmp_path / "ray", "--engine", "ray", "--workers", "2", *SMALLER,
                       methods="fi", objects="cube", seeds="0")) == 0  # fmt: skip
    ray_tables = _tables(tmp_path / "ray", capsys)
    local_tables = _tables(tmp_path / "local", capsys)
    for theirs, ours in zip(ray_tables, local_tables, strict=True):
        assert theirs["metric"] == ours["metric"]
        row = next(r for r in ours["rows"] if r["object"] == "cube")
        assert theirs["rows"][0]["cells"]["fi"] == row["cells"]["fi"]
    # the full tables hold every method and object (cells over several seeds: test_leaderboard)
    assert {m for t in local_tables for m in t["methods"]} == {"fi", "er"}
    seeds = [c["n"] for t in local_tables for r in t["rows"] if r["object"] != "all"
             for c in r["cells"].values()]  # fmt: skip
    assert seeds == [1] * len(seeds) and len(seeds) == 3 * 2 * 2  # tables x objects x methods


def test_a_killed_sweep_finishes_without_redoing_complete_runs(tmp_path: Path, env) -> None:
    out = tmp_path / "sweep"
    grid = _sweep(out, "--workers", "1", *SMALLER, methods="fi", objects="cube", seeds="0-1")
    command = [str(SCRIPTS / "rxr-bench"), *grid]
    log = tmp_path / "sweep.log"  # a file, as a sweep in the background writes to one
    buffered = {k: v for k, v in env.items() if k != "PYTHONUNBUFFERED"}  # Python's default
    with log.open("w") as handle:
        process = subprocess.Popen(command, env=buffered, start_new_session=True,
                                   stdout=handle, stderr=subprocess.DEVNULL)  # fmt: skip
    first = out / "fi-gait-cube-mujoco-s0-smoke+custom" / "evaluation.json"
    second = out / "fi-gait-cube-mujoco-s1-smoke+custom"
    # the first run's line reaches the log while the second runs: each run is logged as it
    # ends, not when the sweep exits (nor lost with the buffer when it is killed)
    deadline = time.monotonic() + 240
    while "[1/2] fi-gait-cube" not in log.read_text() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert "[1/2] fi-gait-cube-mujoco-s0: complete" in log.read_text(), log.read_text()
    assert _status(first.parent) == "complete" and _status(second) != "complete"
    os.killpg(process.pid, signal.SIGKILL)  # the sweep and the run in progress
    process.wait()
    stamp = first.stat().st_mtime_ns
    rerun = subprocess.run(command, env=env, capture_output=True, text=True, timeout=400)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    summary = json.loads((out / "sweep.json").read_text())
    statuses = {c["cell"]["seed"]: c["status"] for c in summary["finished"]}
    assert statuses[0] == "skipped" and set(statuses.values()) <= {"skipped", "complete"}
    assert first.stat().st_mtime_ns == stamp  # not redone
    for seed in (1,):  # killed while it ran: resumed or redone
        run = out / f"fi-gait-cube-mujoco-s{seed}-smoke+custom"
        state = json.loads((run / "status.json").read_text())
        assert state["status"] == "complete"


def test_a_crashing_cell_is_reported_and_the_rest_complete(
    tmp_path: Path, env, tmp_path_factory: pytest.TempPathFactory
) -> None:
    site = pip_install_target(PACKAGES / "crashing_plugin", tmp_path_factory.mktemp("crash"))
    environment = {**env, "PYTHONPATH": str(site)}
    out = tmp_path / "sweep"
    result = subprocess.run(
        [str(SCRIPTS / "rxr-bench"), *_sweep(out, "--workers", "2", "--retries", "1", *SMALLER,
                                             methods="fi,crashing", objects="cube", seeds="0")],
        env=environment, capture_output=True, text=True, timeout=400,
    )  # fmt: skip
    assert result.returncode == 1
    assert "1 run, 0 already complete, 1 failed" in result.stdout
    failed = [line for line in result.stdout.splitlines() if line.startswith("  FAILED")]
    assert len(failed) == 1 and "crashing-gait-cube-mujoco-s0" in failed[0]
    log = Path(failed[0].rsplit("(log ", 1)[1].rstrip(")"))
    assert log.read_text().count("planted crash") >= 2  # the first attempt and one retry
    summary = json.loads((out / "sweep.json").read_text())
    by_method = {c["cell"]["method"]: c for c in summary["finished"]}
    assert by_method["fi"]["status"] == "complete"
    assert by_method["crashing"]["status"] == "failed" and by_method["crashing"]["attempts"] == 2
    # paths relative to the sweep's folder: the folder can be moved or shipped
    assert by_method["fi"]["directory"] == "fi-gait-cube-mujoco-s0-smoke+custom"
    assert (out / by_method["crashing"]["log"]).read_text() == log.read_text()
    assert by_method["crashing"]["log"].startswith("logs/")


def test_bad_grids_are_usage_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(_sweep(tmp_path, methods="fi,rxx")) == 2
    assert "did you mean 'rxr'" in capsys.readouterr().err
    assert main(_sweep(tmp_path, seeds="3-1")) == 2
    assert main(_sweep(tmp_path, "--set", "bogus=1")) == 2
    assert not (tmp_path / "sweep.json").exists()


def test_task_options_reach_every_cell_and_bad_ones_stop_the_grid(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = SweepSpec(
        methods=("fi",), tasks=("gait",), objects=("cube",), seeds=(0,), budget="smoke",
        out=tmp_path, task_options=("transfer=true",),
    )  # fmt: skip
    [cell] = spec.cells()
    directory = spec.directory(cell)
    assert directory.name == "fi-gait-cube-mujoco-s0-smoke-transfer_true"
    command = cell_command(spec, cell, directory)
    assert command[command.index("--task-option") + 1] == "transfer=true"
    assert main(_sweep(tmp_path, "--task-option", "transfr=true")) == 2
    assert "no option 'transfr'" in capsys.readouterr().err
    assert main(_sweep(tmp_path, "--task-option", "target_speed=9")) == 2
    assert "target_speed must be within" in capsys.readouterr().err
    assert not (tmp_path / "sweep.json").exists()


def test_a_run_recorded_before_a_budget_field_existed_is_the_same_budget() -> None:
    current = get_budget("small").as_dict()
    older = {k: v for k, v in current.items() if k != "tree_batch"}
    assert recorded_budget(older) == current
    assert recorded_budget({**older, "tree_batch": 16}) != current

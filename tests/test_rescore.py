"""``rxr-bench rescore``: stored results of an older protocol version brought to the current
one from their stored outcomes, so old and new runs share a table without re-running."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rxr_bench_plugins.protocols.revolutions import Revolutions
from tests.planted import plant_run

# Ten 60-s trials as a flick-and-drop policy scores them: four turn ~0.8 rad and drop within
# 0.3 s, six hold for the whole trial turning 2 rad.
HELD_STEPS = [3, 2, 3, 3, 600, 600, 600, 600, 600, 600]
HELD_ROTATION = [0.9, 0.6, 0.8, 0.95, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0]
V2_SPEED = sum(r / (s * 0.1) for r, s in zip(HELD_ROTATION, HELD_STEPS, strict=True)) / 10
V3_SPEED = sum(HELD_ROTATION) / (sum(HELD_STEPS) * 0.1)


def _store_v2(run: Path) -> None:
    """Give a planted run a revolutions v2 result (and a sim target's), as v2 wrote them."""
    evaluation = json.loads((run / "evaluation.json").read_text())
    evaluation["protocols"]["revolutions"] = {
        "version": "2",
        "episodes": 10,
        "horizon": 600,
        "from_grasp": True,
        "metrics": {"median_revolutions": 0.0, "mean_speed": V2_SPEED,
                    "mean_rotation_z": sum(HELD_ROTATION) / 10},
        "leaderboard": ["median_revolutions", "mean_speed"],
        "lower_is_better": [],
        "per_episode": {"returns": [0.0] * 10, "rotation_z": HELD_ROTATION,
                        "held_rotation_z": HELD_ROTATION, "held_steps": HELD_STEPS,
                        "success": [0] * 10},
    }  # fmt: skip
    (run / "evaluation.json").write_text(json.dumps(evaluation))
    trials = [
        {"revolutions": 0, "rotation": r, "seconds": max(s, 1) * 0.1, "dropped": s < 600,
         "steps": s, "stopped": "", "late_periods": 0, "bus_ms_mean": None,
         "bus_ms_max": None, "speed": r / (s * 0.1)}
        for r, s in zip(HELD_ROTATION, HELD_STEPS, strict=True)
    ]  # fmt: skip
    target = {
        "target": {"name": "sim", "version": "1"},
        "protocol": {"name": "revolutions", "version": "2", "trials": 10, "trial_seconds": 60},
        "complete": True,
        "trials": trials,
        "metrics": {"median_revolutions": 0.0, "mean_speed": V2_SPEED,
                    "mean_rotation_z": sum(HELD_ROTATION) / 10, "drops": 4.0},
    }  # fmt: skip
    (run / "targets").mkdir()
    (run / "targets" / "sim-revolutions.json").write_text(json.dumps(target))


def test_rescoring_brings_v2_revolutions_to_v3_and_lets_old_and_new_runs_share_a_table(
    tmp_path: Path, cli_inline
) -> None:
    assert Revolutions.version == "3" and "2" in Revolutions.rescores
    old = plant_run(tmp_path, "fi", "cube", 0, 1.0)
    _store_v2(old)
    new = plant_run(tmp_path, "fi", "cube", 1, 2.0)
    evaluation = json.loads((new / "evaluation.json").read_text())
    evaluation["protocols"]["revolutions"]["version"] = "3"
    (new / "evaluation.json").write_text(json.dumps(evaluation))
    untouched = (new / "evaluation.json").read_text()

    refused = cli_inline("leaderboard", str(tmp_path))
    assert refused.returncode == 2
    assert "protocol versions" in refused.stderr and "rxr-bench rescore" in refused.stderr

    done = cli_inline("rescore", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert "1 of 2 run directories rescored" in done.stderr
    assert f"mean_speed {V2_SPEED:.4g} -> {V3_SPEED:.4g}" in done.stdout
    result = json.loads((old / "evaluation.json").read_text())["protocols"]["revolutions"]
    assert result["version"] == "3"
    assert result["metrics"]["mean_speed"] == pytest.approx(V3_SPEED)  # 0.035, not 1.99
    assert result["rescored_from"] == {
        "version": "2",
        "metrics": {"median_revolutions": 0.0, "mean_speed": V2_SPEED,
                    "mean_rotation_z": pytest.approx(sum(HELD_ROTATION) / 10)},
    }  # fmt: skip
    assert result["per_episode"]["held_steps"] == HELD_STEPS  # outcomes kept as they were
    target = json.loads((old / "targets" / "sim-revolutions.json").read_text())
    assert target["protocol"]["version"] == "3" and target["protocol"]["rescored_from"]
    assert target["metrics"]["mean_speed"] == pytest.approx(V3_SPEED)
    assert target["metrics"]["drops"] == 4.0
    assert (new / "evaluation.json").read_text() == untouched  # current already

    again = cli_inline("rescore", str(tmp_path))
    assert "0 of 2 run directories rescored" in again.stderr and again.stdout == ""
    board = cli_inline("leaderboard", str(tmp_path), "--format", "json")
    assert board.returncode == 0, board.stderr
    versions = {t["protocol_version"] for t in json.loads(board.stdout)["tables"]}
    assert "3" in versions and "2" not in versions


def test_a_version_the_protocol_cannot_rescore_is_left_alone(tmp_path: Path, cli_inline) -> None:
    run = plant_run(tmp_path, "fi", "cube", 0, 1.0)  # planted revolutions v1: other episodes
    before = (run / "evaluation.json").read_text()
    done = cli_inline("rescore", str(run))
    assert done.returncode == 0 and done.stdout == ""
    assert (run / "evaluation.json").read_text() == before
    missing = cli_inline("rescore", str(tmp_path / "nowhere"))
    assert missing.returncode == 2 and "nowhere does not exist" in missing.stderr

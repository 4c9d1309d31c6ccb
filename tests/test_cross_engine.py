"""The two engines side by side: the same actions from the same grasp, and a policy trained
on one engine evaluated on the other's version of the evaluation set, read into the
leaderboard."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from rxr_bench.envs import BatchedTaskEnv
from rxr_bench.task import quat_angle
from tests.conftest import CliRunner

SAME_ACTIONS_BOUNDS = {
    # measured at this commit over 1 s (10 control periods): hold 1.1 mm / 0.4 deg,
    # noise 0.1: 2.1 mm / 4.3 deg; the bounds leave about 2x for engine updates
    "hold": (0.0, 3e-3, 1.0),
    "noise 0.1": (0.1, 5e-3, 8.0),
}


def _poses(env: BatchedTaskEnv, start: np.ndarray, actions: np.ndarray) -> list[tuple]:
    env.reset(seed=0, options={"state": start[None]})
    readout = env.batch.readout
    poses = [(readout.object_pos[0].copy(), readout.object_quat[0].copy())]
    for action in actions:
        _, _, terminated, _, _ = env.step(action[None])
        assert not terminated.any(), "the object fell: the comparison would be meaningless"
        readout = env.batch.readout
        poses.append((readout.object_pos[0].copy(), readout.object_quat[0].copy()))
    return poses


@pytest.mark.parametrize("case", list(SAME_ACTIONS_BOUNDS))
def test_the_same_actions_from_the_same_grasp_part_the_engines_by_a_bounded_amount(
    case: str, record_property: pytest.RecordProperty
) -> None:
    sigma, position_bound, angle_bound = SAME_ACTIONS_BOUNDS[case]
    envs = {name: BatchedTaskEnv(1, "gait", "cube", simulator=name)
            for name in ("mujoco", "pybullet")}  # fmt: skip
    try:
        # One start state for both: MuJoCo's settled grasp, written into each engine's state.
        mujoco = envs["mujoco"].simulator
        grasp = mujoco.readout(mujoco.initial_state()[None])
        actions = np.clip(np.random.default_rng(0).normal(0.0, sigma, (10, 15)), -1.0, 1.0)
        poses = {}
        for name, env in envs.items():
            start = env.simulator.make_state(
                grasp.q[0], grasp.object_pos[0], grasp.object_quat[0],
                setpoint=grasp.setpoint[0], target=grasp.target[0],
            )  # fmt: skip
            poses[name] = _poses(env, start, actions)
    finally:
        for env in envs.values():
            env.close()
    pairs = list(zip(poses["mujoco"], poses["pybullet"], strict=True))
    apart = np.array([np.linalg.norm(a[0] - b[0]) for a, b in pairs])
    angle = np.degrees([float(quat_angle(a[1][None], b[1][None])[0]) for a, b in pairs])
    figures = f"{case}: max {apart.max() * 1e3:.2f} mm, {angle.max():.2f} deg over 1 s"
    record_property("engine_gap", figures)
    print(figures)
    assert apart[0] == pytest.approx(0.0, abs=1e-9) and angle[0] == pytest.approx(0.0, abs=1e-6)
    assert apart.max() <= position_bound and angle.max() <= angle_bound, figures
    assert apart.max() > 0.0  # two engines, not one twice


def test_a_run_evaluated_on_the_other_engine_gets_its_own_leaderboard_columns(
    cli: CliRunner, pybullet_smoke_run: Path, tmp_path: Path
) -> None:
    """The PyBullet-trained smoke run (shared with the PyBullet pipeline test, so the suite
    builds PyBullet's evaluation set once) evaluated on MuJoCo: stored beside the run on
    MuJoCo's own evaluation set, read into columns of their own, never into the run's cell."""
    out = tmp_path / "runs" / "rxr_ipt"
    shutil.copytree(pybullet_smoke_run, out)  # the fixture's run stays as it was made
    result = cli("evaluate", str(out), "--simulator", "mujoco", "--protocol", "returns",
                 "--json")  # fmt: skip
    assert result.returncode == 0, result.stderr
    stored = json.loads(result.stdout)
    assert stored["simulator"] == "mujoco" and stored["trained_on"] == "pybullet"
    assert list(stored["protocols"]) == ["returns"]
    own = json.loads((out / "evaluation.json").read_text())
    assert stored["eval_set"]["digest"] != own["eval_set"]["digest"]  # MuJoCo's own set
    assert json.loads((out / "engines" / "mujoco-evaluation.json").read_text()) == stored
    board = cli("leaderboard", str(tmp_path / "runs"), "--format", "json")
    assert board.returncode == 0, board.stderr
    tables = {(t["protocol"], t["metric"]): t for t in json.loads(board.stdout)["tables"]}
    across = tables["returns across engines", "mean_return"]
    assert across["methods"] == ["rxr_ipt", "rxr_ipt · mujoco", "rxr_ipt · mujoco gap"]
    cells = across["rows"][0]["cells"]
    own_return = own["protocols"]["returns"]["metrics"]["mean_return"]
    mujoco_return = stored["protocols"]["returns"]["metrics"]["mean_return"]
    assert cells["rxr_ipt"]["values"] == [own_return]
    assert cells["rxr_ipt · mujoco"]["values"] == [mujoco_return]
    assert cells["rxr_ipt · mujoco gap"]["values"] == [pytest.approx(mujoco_return - own_return)]
    # The run's own table is untouched by the other engine's numbers.
    assert tables["returns", "mean_return"]["methods"] == ["rxr_ipt"]
    refused = cli("evaluate", str(out), "--simulator", "pybullet")
    assert refused.returncode == 2 and "was trained on pybullet" in refused.stderr

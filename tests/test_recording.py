"""MCAP recordings of evaluation episodes and trees, read back with the mcap reader; cut-off
files; re-simulation from a recording on real MuJoCo."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from mcap.reader import make_reader

from rxr_bench.budgets import get_budget
from rxr_bench.cli import main
from rxr_bench.envs import EpisodeBatch, build_parts
from rxr_bench.evaluation.evalset import build_eval_set
from rxr_bench.protocols import EpisodePlan, run_episodes
from rxr_bench.recording import Recorder, read_recording
from rxr_bench.training.ppo import ActorCritic, PPOConfig
from rxr_bench.tree.store import TreeStore


class PoseLog:
    """A plain log of object positions per episode, fed like a recorder."""

    def begin(self, label, states, goals, readout) -> None:
        self.poses = [[readout.object_pos[i].copy()] for i in range(len(states))]

    def step(self, readout, actions, active, ended) -> None:
        for i in np.flatnonzero(active):
            self.poses[i].append(readout.object_pos[i].copy())

    def end(self, outcomes, dt) -> None:
        self.outcomes = outcomes


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("recording")
    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 2}, None)
    eval_set = build_eval_set(sim, task, "cube", get_budget("smoke"), TreeStore(root / "cache"))
    batch = EpisodeBatch(task, sim, 1)
    torch.manual_seed(0)
    net = ActorCritic.create(batch.observation_space.shape[0], batch.critic_size, 15, PPOConfig())

    def policy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net.actor.mean_action(torch.from_numpy(obs)).numpy()

    plan = EpisodePlan(starts=4, horizon=40)
    path = root / "eval.mcap"
    metadata = {"task": "gait", "object": "cube", "simulator": "mujoco", "config": {"a": 1}}
    with Recorder(path, metadata) as recorder:
        records = run_episodes(policy, task, sim, eval_set, plan, recorder, "returns")
    log = PoseLog()
    run_episodes(policy, task, sim, eval_set, plan, log, "returns")
    sim.close()
    return path, records, log


def test_episodes_read_back_with_the_mcap_reader(recorded) -> None:
    path, records, log = recorded
    with path.open("rb") as handle:
        reader = make_reader(handle)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        objects: dict[int, list] = {}
        frames = 0
        for _, channel, message in reader.iter_messages():
            data = json.loads(message.data)
            if channel.topic == "/object":
                objects.setdefault(data["episode"], []).append(data["position"])
            elif channel.topic == "/tf":
                frames += 1
    assert json.loads(metadata["rxr-bench"]["config"]) == {"a": 1}
    assert sorted(objects) == [0, 1, 2, 3]
    for episode, positions in objects.items():
        assert len(positions) == records.length[episode] + 1  # the start and every step
        np.testing.assert_array_equal(np.array(positions), np.array(log.poses[episode]))
    # palm + 15 finger links + object, per recorded step
    assert frames == 17 * sum(len(p) for p in objects.values())


def test_a_cut_off_file_yields_its_complete_chunks(recorded, tmp_path: Path) -> None:
    path, _, _ = recorded
    full = read_recording(path)
    assert full.complete
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    partial = read_recording(cut)
    assert not partial.complete
    assert 0 < len(partial.messages) < len(full.messages)
    assert partial.messages == full.messages[: len(partial.messages)]
    assert partial.metadata == full.metadata


def test_replay_summarises_and_resimulates_to_1e_9(
    recorded, capsys: pytest.CaptureFixture[str]
) -> None:
    path, records, _ = recorded
    longest = int(np.argmax(records.length))
    assert main(["replay", str(path), "--resimulate", str(longest), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["topics"]["/episode"] == 8 and len(report["episodes"]) == 4
    assert report["episodes"][longest]["steps"] == records.length[longest]
    resim = report["resimulation"]
    assert resim["steps"] == records.length[longest] and resim["reproduces"]
    assert resim["max_position_error"] <= 1e-9
    assert main(["replay", str(path), "--resimulate", "9"]) == 2
    assert "no episode 9" in capsys.readouterr().err


def test_evaluate_records_episodes_and_metrics(tmp_path: Path, monkeypatch, capsys) -> None:
    from rxr_bench.plugins import get_registry
    from rxr_bench.resolve import RunRequest, resolve_run
    from rxr_bench.runner import Run

    request = RunRequest(method="fi", task="gait", object="cube")
    run = Run.create(
        resolve_run(get_registry(), request),
        get_budget("smoke"),
        tmp_path / "run",
        progress=False,
        log=False,
    )
    run.record = tmp_path / "run.mcap"
    run.execute()
    evaluation = json.loads((tmp_path / "run" / "evaluation.json").read_text())
    recording = read_recording(tmp_path / "run.mcap")
    assert recording.complete
    assert json.loads(recording.metadata["config"])["request"]["method"] == "fi"
    assert recording.metrics() == {k: v["metrics"] for k, v in evaluation["protocols"].items()}
    # 10 returns episodes and 10 revolutions trials (the smoke evaluation set)
    assert len(recording.episodes()) == 20
    assert main(["replay", str(tmp_path / "run.mcap")]) == 0
    assert "metrics    returns: mean_return" in capsys.readouterr().out


def test_replay_of_a_file_that_is_not_a_recording(tmp_path: Path, capsys) -> None:
    (tmp_path / "x.mcap").write_bytes(b"not an mcap file at all")
    assert main(["replay", str(tmp_path / "x.mcap")]) == 2
    assert "not an rxr-bench MCAP recording" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "missing.mcap")]) == 2


def test_tree_recording_draws_nodes_and_edges(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "tree.mcap"
    code = main(
        [
            "tree",
            "--object",
            "cube",
            "--nodes",
            "15",
            "--kmax",
            "4",
            "--cache",
            str(tmp_path),
            "--hold-sample",
            "0",
            "--record",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 0
    recording = read_recording(out)
    updates = [m for t, _, m in recording.messages if t == "/tree"]
    assert updates
    final = updates[-1]["entities"][0]
    assert len(final["spheres"]) == 15
    assert len(final["lines"][0]["points"]) == 2 * 14  # one segment per edge
    assert json.loads(recording.metadata["tree"])["params"]["kmax"] == 4
    assert main(["tree", "--object", "cube", "--record", str(tmp_path / "x.json")]) == 2

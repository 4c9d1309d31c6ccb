"""Evaluation protocols and evaluation sets, on real MuJoCo: scoring, determinism, and that
the evaluation states are fixed, versioned and not a method's training resets."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

from rxr_bench.budgets import get_budget
from rxr_bench.build import build_simulator
from rxr_bench.cli import main
from rxr_bench.envs import EpisodeBatch, build_parts, load_task
from rxr_bench.evaluation.evalset import EVAL_SET_VERSION, build_eval_set
from rxr_bench.evaluation.reference import reference_policy
from rxr_bench.grasp import PLACEMENT_SHIFT
from rxr_bench.plugins import get_registry
from rxr_bench.protocols import EpisodePlan, EpisodeRecords, plan_starts, run_episodes
from rxr_bench.resets import episode_check
from rxr_bench.resolve import RunRequest, resolve_run
from rxr_bench.runner import Run, deterministic, evaluate_policy, load_protocols
from rxr_bench.training.ppo import ActorCritic, PPOConfig
from rxr_bench.tree.store import TreeStore
from rxr_bench_plugins.protocols.returns import Returns
from rxr_bench_plugins.protocols.revolutions import Revolutions
from rxr_bench_plugins.protocols.success_rate import SuccessRate
from rxr_bench_plugins.reset_sources.tree_source import TreeResets


def records(rotation, held, dropped, returns=None, success=None) -> EpisodeRecords:
    n = len(rotation)
    return EpisodeRecords(
        returns=np.asarray(returns if returns is not None else np.zeros(n), dtype=float),
        success=np.asarray(success if success is not None else np.zeros(n), dtype=bool),
        dropped=np.asarray(dropped, dtype=bool),
        rotation_z=np.asarray(rotation, dtype=float),
        held_rotation_z=np.asarray(rotation, dtype=float),
        held_steps=np.asarray(held),
        length=np.asarray(held) + np.asarray(dropped, dtype=int),
        control_dt=0.1,
    )


def test_revolutions_counts_whole_turns_before_the_drop() -> None:
    two_pi = 2 * math.pi
    rec = records(
        rotation=[0.5, two_pi + 0.1, 2 * two_pi - 0.01, 5 * two_pi, -3.0],
        held=[10, 100, 200, 600, 30],
        dropped=[True, True, True, False, True],
    )
    scores = Revolutions().score(rec)
    assert scores["median_revolutions"] == 1.0  # whole turns 0, 1, 1, 5, 0
    # all the rotation over all the time held (v3), not the mean of the trials' own speeds
    # (v2: 0.5 rad in 1 s would count 0.5 rad/s beside the 60-s trial's 0.52)
    rotation = 0.5 + (two_pi + 0.1) + (2 * two_pi - 0.01) + 5 * two_pi - 3.0
    assert scores["mean_speed"] == pytest.approx(rotation / (1 + 10 + 20 + 60 + 3))
    plan = Revolutions(trials=10, trial_seconds=60.0).plan(None, 0.1)  # type: ignore[arg-type]
    assert plan == EpisodePlan(starts=10, horizon=600, from_grasp=True)
    with pytest.raises(ValueError, match="trials"):
        Revolutions(trials=0)


def test_returns_and_success_rate_scores() -> None:
    rec = records([0, 0, 0, 0], [5, 100, 100, 2], [True, False, False, True],
                  returns=[-10.0, 5.0, 7.0, -12.0], success=[0, 1, 1, 0])  # fmt: skip
    scores = Returns().score(rec)
    assert scores["mean_return"] == pytest.approx(-2.5)
    assert scores["drop_rate"] == 0.5
    assert SuccessRate().score(rec) == {"success_rate": 0.5}


def test_protocols_apply_to_their_tasks() -> None:
    assert [p.name for p in load_protocols("gait")] == ["returns", "revolutions"]
    assert [p.name for p in load_protocols("g2r")] == ["returns", "success_rate"]


@pytest.fixture(scope="module")
def parts(tmp_path_factory: pytest.TempPathFactory):
    cache = Path(os.environ["RXR_BENCH_CACHE"])  # the suite's: smoke evaluation sets, once
    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 2}, None)
    yield task, sim, cache
    sim.close()


def test_eval_set_is_fixed_and_never_a_training_reset(parts, monkeypatch) -> None:
    task, sim, cache = parts
    monkeypatch.setenv("RXR_BENCH_CACHE", str(cache))
    budget = get_budget("smoke")
    first = build_eval_set(sim, task, "cube", budget, TreeStore(cache))
    again = build_eval_set(sim, task, "cube", budget, TreeStore(cache))
    assert first.digest == again.digest and len(first) == budget.eval_episodes
    assert first.describe()["version"] == EVAL_SET_VERSION
    training = TreeResets(sim, "gait", nodes=budget.tree_nodes * 4, reset_nodes=budget.tree_nodes)
    states = training.result.tree.states  # every node of the training tree, not only resets
    distance = np.abs(first.states[:, None, :] - states[None, :, :]).max(axis=-1)
    assert distance.min() > 1e-6
    # the states come from the evaluation tree's most-rotated paths, not its root
    root = sim.initial_state()
    assert np.abs(first.states - root).max(axis=-1).min() > 1e-6


def test_evaluation_depends_on_the_weights_alone(parts, monkeypatch) -> None:
    task, sim, cache = parts
    monkeypatch.setenv("RXR_BENCH_CACHE", str(cache))
    batch = EpisodeBatch(task, sim, 1)
    torch.manual_seed(3)
    net = ActorCritic.create(batch.observation_space.shape[0], batch.critic_size, 15, PPOConfig())
    budget = get_budget("smoke")
    seed0 = RunRequest(method="fi", task="gait", object="cube", seed=0)
    seed5 = RunRequest(method="rxr", task="gait", object="cube", seed=5)
    a = evaluate_policy(deterministic(net), task, sim, seed0, budget)
    b = evaluate_policy(deterministic(net), task, sim, seed5, budget)
    assert a == b
    assert set(a["protocols"]) == {"returns", "revolutions"}
    revolutions = a["protocols"]["revolutions"]
    # ten trials, of the budget's trial length (smoke: 10 s, 100 control periods)
    assert revolutions["episodes"] == 10 and revolutions["horizon"] == 100
    assert budget.trial_seconds == 10 and get_budget("small").trial_seconds == 60
    torch.manual_seed(4)
    other = ActorCritic.create(batch.observation_space.shape[0], batch.critic_size, 15,
                               PPOConfig())  # fmt: skip
    assert evaluate_policy(deterministic(other), task, sim, seed0, budget) != a


def test_run_episodes_stops_at_drops_and_runs_the_horizon(parts, monkeypatch) -> None:
    task, sim, cache = parts
    monkeypatch.setenv("RXR_BENCH_CACHE", str(cache))
    eval_set = build_eval_set(sim, task, "cube", get_budget("smoke"), TreeStore(cache))

    def hold_still(observations: np.ndarray) -> np.ndarray:
        return np.zeros((len(observations), 15))

    def open_hand(observations: np.ndarray) -> np.ndarray:
        return np.full((len(observations), 15), -1.0)  # every joint opens at full speed

    plan = EpisodePlan(starts=4, horizon=30)
    held = run_episodes(hold_still, task, sim, eval_set, plan)
    # Evaluation states pass the whole-episode hold check: holding still keeps every one.
    assert len(held) == 4 and not held.dropped.any()
    assert np.all(held.length == 30) and np.all(held.held_steps == 30)
    opened = run_episodes(open_hand, task, sim, eval_set, plan)
    assert opened.dropped.all()  # ...and opening the hand drops every one, early
    assert np.all(opened.length < 30)
    assert np.all(opened.held_steps == opened.length - 1)  # the drop step does not count


def test_evaluate_command_reproduces_the_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``rxr-bench evaluate RUN`` gives the run's own evaluation.json, number for number."""
    request = RunRequest(method="fi", task="gait", object="cube")
    run = Run.create(resolve_run(get_registry(), request), get_budget("smoke"),
                     tmp_path / "run", progress=False, log=False)  # fmt: skip
    run.execute()
    stored = json.loads((tmp_path / "run" / "evaluation.json").read_text())
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "run"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == stored
    assert main(["evaluate", str(tmp_path / "nothing")]) == 2
    assert "not a run directory" in capsys.readouterr().err


def test_eval_set_states_hold_a_whole_episode_with_the_setpoints_held(parts, monkeypatch):
    """Evaluation set v3: every state keeps the object for the task's whole episode under
    constant setpoints (simulated afresh here), so a table measures policies, not falls; the
    states come in equal shares from the budget's evaluation trees (seeds in a row)."""
    task, sim, cache = parts
    monkeypatch.setenv("RXR_BENCH_CACHE", str(cache))
    store = TreeStore(cache)
    budget = get_budget("smoke")
    eval_set = build_eval_set(sim, task, "cube", budget, store)
    described = eval_set.describe()
    assert described["version"] == "3" and described["hold_check"] == "episode-20s-c1"
    assert 0 < described["candidates"] <= described["path_nodes"]
    assert described["tree_count"] == budget.eval_tree_count == 2
    assert episode_check(task, sim).run(sim, eval_set.states).all()
    trees = [store.load(key)[0] for key in eval_set.tree_key.split("+")]
    assert len(trees) == 2
    owner = [
        [i for i, tree in enumerate(trees) if (tree.states == state).all(axis=1).any()]
        for state in eval_set.states
    ]
    assert all(len(o) == 1 for o in owner)  # every state is a node of exactly one tree
    assert [o[0] for o in owner] == [0] * 5 + [1] * 5  # 10 states: five from each


def test_revolutions_trials_start_from_the_placed_grasp(parts, monkeypatch) -> None:
    """Trial i starts from the start grasp placed with its own seeded error: ten different
    grasps, the same on every call, each within the documented error of the grasp, and all
    of them hold for a 60-s trial when nothing moves."""
    task, sim, cache = parts
    monkeypatch.setenv("RXR_BENCH_CACHE", str(cache))
    eval_set = build_eval_set(sim, task, "cube", get_budget("smoke"), TreeStore(cache))
    plan = Revolutions().plan(task, sim.hand.control_dt)
    assert plan.from_grasp and plan.starts == 10 and plan.horizon == 600
    states, _ = plan_starts(plan, task, sim, eval_set)
    assert np.array_equal(states[3], sim.placed_grasp(3))
    assert len({s.tobytes() for s in states}) == 10
    position = sim.object_pose(states)[0]
    shift = np.linalg.norm(position[:, :2] - sim.object_pose(sim.initial_state())[0][:2], axis=1)
    assert np.all(shift < 2 * np.sqrt(2) * PLACEMENT_SHIFT) and np.all(shift > 0)
    hold = reference_policy("hold", sim.hand.n_joints)
    held = run_episodes(hold, task, sim, eval_set, plan)
    assert not held.dropped.any() and np.all(held.length == 600)
    # every step held: the rotation counted in the hand is all the rotation
    assert np.allclose(held.held_rotation_z, held.rotation_z) and held.rotation_z.any()


def test_revolutions_count_only_rotation_turned_in_the_hand() -> None:
    """A trial whose object spun 3 turns after leaving the fingers (held rotation 0.5 rad)
    counts 0 revolutions, not 3."""
    two_pi = 2 * math.pi
    rec = records(rotation=[3 * two_pi, two_pi + 0.2], held=[40, 600], dropped=[True, False])
    rec.held_rotation_z[:] = [0.5, two_pi + 0.2]
    scores = Revolutions().score(rec)
    assert scores["median_revolutions"] == 0.5  # whole turns 0 and 1
    assert scores["mean_rotation_z"] == pytest.approx((0.5 + two_pi + 0.2) / 2)


def test_reference_methods_train_nothing_and_are_evaluated_like_any_method(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``hold`` and ``random`` runs complete with an evaluation.json on the same evaluation
    set as the methods; ``evaluate`` reproduces them; hold's returns are zero actions'.
    Running and evaluating in-process leave the caller's torch thread count as it was."""
    budget = get_budget("smoke")
    evaluations = {}
    callers = torch.get_num_threads()
    torch.set_num_threads(2)  # not the one thread runs use
    try:
        for method in ("hold", "random"):
            request = RunRequest(method=method, task="gait", object="cube", seed=1)
            resolved = resolve_run(get_registry(), request)
            assert resolved.reset_source is None and resolved.pretraining is None
            run = Run.create(resolved, budget, tmp_path / method, progress=False, log=False)
            summary = run.execute()
            assert summary["train_steps_done"] == 0 and not run.checkpoint.exists()
            evaluations[method] = json.loads((tmp_path / method / "evaluation.json").read_text())
            capsys.readouterr()
            assert main(["evaluate", str(tmp_path / method), "--json"]) == 0
            assert json.loads(capsys.readouterr().out) == evaluations[method]
            assert torch.get_num_threads() == 2  # as the caller left it
    finally:
        torch.set_num_threads(callers)
    hold, random = evaluations["hold"], evaluations["random"]
    assert hold["eval_set"] == random["eval_set"]
    assert hold["engine"] == random["engine"] == {"name": "mujoco", "mujoco": mujoco.__version__}
    sim = build_simulator(get_registry(), "mujoco", "cube")
    try:
        task = load_task("gait")
        eval_set = build_eval_set(sim, task, "cube", budget)
        zeros = run_episodes(lambda o: np.zeros((len(o), 15)), task, sim, eval_set, EpisodePlan())
    finally:
        sim.close()
    assert hold["protocols"]["returns"]["per_episode"]["returns"] == zeros.returns.tolist()
    assert random["protocols"]["returns"]["metrics"] != hold["protocols"]["returns"]["metrics"]

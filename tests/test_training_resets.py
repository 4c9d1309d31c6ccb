"""Each reset source reaches training: the episodes PPO collects start where the source says,
explored restarts see what the policy visited, and the gravity curriculum changes the physics
the collector steps. Real MuJoCo, through the same collector training uses."""

from __future__ import annotations

import numpy as np
import pytest

from rxr_bench.build import build_simulator
from rxr_bench.envs import EpisodeBatch, load_task
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.errors import UsageError
from rxr_bench.plugins import get_registry
from rxr_bench.training.ppo import ActorCritic, PPOConfig

COPIES = 4


@pytest.fixture
def sim():
    simulator = build_simulator(get_registry(), "mujoco", "cube", options={"nthread": 1})
    yield simulator
    simulator.close()


def _source(sim, name: str, **options):
    factory = get_registry().get("reset_source", name).load_factory()
    return factory(sim, "gait", seed=0, **options)


def _collect(sim, source, steps: int) -> tuple[RxrTorchEnv, list[np.ndarray]]:
    """Collect ``steps`` steps per copy with an untrained policy (its initial noise makes
    episodes end); return the env and the start state of every episode begun."""
    batch = EpisodeBatch(load_task("gait"), sim, COPIES, "down", source)
    starts: list[np.ndarray] = []
    reset = batch.reset

    def recording_reset(index, rng, states=None, goals=None):
        reset(index, rng, states, goals)
        starts.extend(batch.states[index].copy())

    batch.reset = recording_reset
    env = RxrTorchEnv(batch, source, seed=0)
    config = PPOConfig(init_std=1.0)  # wild actions: copies drop and restart within the test
    net = ActorCritic.create(
        batch.observation_space.shape[0], batch.critic_size, sim.hand.n_joints, config
    )
    collector = net.collector(env, COPIES * steps, COPIES * steps)
    try:
        for _ in collector:
            pass
    finally:
        collector.shutdown()
    return env, starts


def _rows_of(rows: np.ndarray, states: list[np.ndarray]) -> np.ndarray:
    return np.array([np.any(np.all(rows == s, axis=1)) for s in states])


def test_rxr_tree_episodes_start_from_its_path_states(sim, tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("RXR_BENCH_CACHE", str(tmp_path))
    source = _source(sim, "rxr_tree", nodes=40, reset_nodes=20, kmax=8, episode_hold=False)
    _, starts = _collect(sim, source, 60)
    assert len(starts) > COPIES  # episodes ended and restarted during collection
    assert _rows_of(source.states(), starts).all()
    distinct = {s.tobytes() for s in starts}
    assert len(distinct) >= 4  # drawn across the paths, not one state repeated
    initial = sim.initial_state()
    assert sum(np.array_equal(s, initial) for s in starts) < len(starts) / 2


def test_rxr_tree_with_several_trees_hands_out_every_trees_paths(sim, tmp_path, monkeypatch):
    monkeypatch.setenv("RXR_BENCH_CACHE", str(tmp_path))
    options = {"nodes": 40, "reset_nodes": 20, "kmax": 8, "episode_hold": False}
    both = _source(sim, "rxr_tree", trees=2, **options)
    first = _source(sim, "rxr_tree", **{**options, "nodes": 20, "reset_nodes": 10})
    second = _source(sim, "rxr_tree", tree_seed=1, **{**options, "nodes": 20, "reset_nodes": 10})
    assert [grown.params.seed for grown in both.trees] == [0, 1]
    assert np.array_equal(both.states(), np.concatenate([first.states(), second.states()]))
    assert not _rows_of(first.states(), list(second.states())).all()  # two families of states
    _, starts = _collect(sim, both, 60)
    assert _rows_of(both.states(), starts).all()
    assert _rows_of(second.states(), starts).any() and _rows_of(first.states(), starts).any()


def test_rxr_tree_with_a_grasp_share_starts_episodes_from_its_paths_and_an_sgs_pool(
    sim, tmp_path, monkeypatch
) -> None:
    monkeypatch.setenv("RXR_BENCH_CACHE", str(tmp_path))
    options = {"nodes": 40, "reset_nodes": 20, "kmax": 8, "episode_hold": False}
    mixed = _source(sim, "rxr_tree", grasp_share=0.5, pool=4, **options)
    assert mixed.grasps is not None and len(mixed.grasps.pool) == 4
    assert not _rows_of(mixed.reset_states, list(mixed.grasps.pool)).any()
    _, starts = _collect(sim, mixed, 60)
    from_pool = _rows_of(mixed.grasps.pool, starts)
    assert (from_pool | _rows_of(mixed.reset_states, starts)).all()
    assert 0.2 < from_pool.mean() < 0.8  # both kinds, about half each
    draws = mixed.sample(np.random.default_rng(1), 2000)
    assert abs(_rows_of(mixed.grasps.pool, list(draws)).mean() - 0.5) < 0.05


def test_rxr_tree_with_a_few_tips_share_starts_that_share_from_its_lightly_held_states(
    sim, tmp_path, monkeypatch
) -> None:
    from rxr_bench_plugins.reset_sources.tree_source import FEW_TIPS

    monkeypatch.setenv("RXR_BENCH_CACHE", str(tmp_path))
    options = {"nodes": 40, "reset_nodes": 20, "kmax": 8, "episode_hold": False}
    plain = _source(sim, "rxr_tree", **options)
    light = _source(sim, "rxr_tree", few_tips_share=0.5, **options)
    tips = sim.readout(plain.states()).tip_contact.sum(axis=-1)
    few = tips <= FEW_TIPS
    assert 0 < few.mean() < 0.8  # the mechanism has something to shift
    assert np.array_equal(light.states(), plain.states())
    assert np.array_equal(light.few_tips, plain.states()[few])

    def few_share(source) -> float:
        draws = source.sample(np.random.default_rng(1), 2000)
        return float((sim.readout(draws).tip_contact.sum(axis=-1) <= FEW_TIPS).mean())

    # half from the lightly held states, the other half uniform over all of them
    assert few_share(light) == pytest.approx(0.5 + 0.5 * few.mean(), abs=0.04)
    assert few_share(plain) == pytest.approx(few.mean(), abs=0.04)
    _, starts = _collect(sim, light, 60)
    assert _rows_of(light.states(), starts).all()
    with pytest.raises(UsageError, match=r"few_tips_share must be within 0\.\.1, got 2\.0"):
        _source(sim, "rxr_tree", few_tips_share=2.0, **options)


def test_a_grasp_share_outside_0_to_1_is_a_usage_error(sim, tmp_path, monkeypatch) -> None:

    monkeypatch.setenv("RXR_BENCH_CACHE", str(tmp_path))
    with pytest.raises(UsageError, match=r"grasp_share must be within 0\.\.1, got 1\.5"):
        _source(sim, "rxr_tree", nodes=20, reset_nodes=10, kmax=8, grasp_share=1.5)


def test_explored_restarts_record_visited_states_and_restart_from_them(sim) -> None:
    source = _source(sim, "er", capacity=10_000)
    _, starts = _collect(sim, source, 60)
    assert source.seen > 0 and source.size == min(source.seen, 10_000)
    # what it recorded are states the copies passed through, not the initial grasp
    initial = sim.initial_state()
    recorded = source.states()
    assert not np.all(recorded == initial, axis=1).all()
    # restarts after the first episodes come from the recorded states
    later = starts[COPIES:]
    assert later and _rows_of(recorded, later).all()
    assert any(not np.array_equal(s, initial) for s in later)


def test_gravity_curriculum_sets_the_physics_the_collector_steps(sim) -> None:
    source = _source(sim, "gc", anneal_steps=1000)
    assert sim.params.gravity == pytest.approx(-9.81)
    env, _ = _collect(sim, source, 50)  # 200 steps of 1000: a fifth of gravity
    assert env.total_steps == 200
    assert sim.params.gravity == pytest.approx(source.gravity(200))
    assert sim.params.gravity == pytest.approx(-9.81 * 0.2)

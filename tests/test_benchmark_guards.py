"""The speed benchmarks can fail: for every ratio a benchmark asserts, slowing the hot path
it measures on purpose drops the ratio below its floor. (The benchmarks themselves run in
CI, in short mode, after the tests; these run each measurement once, at its smallest.)

The slowdowns are several times what an idle machine needs, so that they still fail the
floors with the machine loaded: a fixed sleep shrinks beside calls that contention has made
slow (with two training runs beside the suite on 2 cores, a 0.02-s sleep per evaluation
observation, 0.01 s per MuJoCo setpoint profile and a 3x update left ratios of 0.66, 0.81
and 0.53, just above their floors). Where a fixed sleep still left a ratio above its floor on
an idle machine whose calls were slower (December 23: a 3-s sleep per PPO update, 0.02 s
per environment step in training and 0.05 s per PyBullet step left 0.57, 0.27 and 0.71
against floors of 0.52, 0.25 and 0.69, and 0.05 s per G-RRT expansion 0.64 against 0.6), the
call is stretched instead: it takes a multiple of its own time, on any machine."""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest

from benchmarks import (
    test_env_speed,
    test_evaluation_speed,
    test_ppo_speed,
    test_pybullet_speed,
    test_simulator_speed,
    test_tree_speed,
)
from rxr_bench.envs import BatchedTaskEnv, EpisodeBatch
from rxr_bench.training.ppo import PPOTrainer
from rxr_bench.tree.grrt import Grower

pytestmark = pytest.mark.serial  # ratios of timings: alone on the machine (beside another
# worker, a 0.05-s sleep per environment step still measured 0.63 of bare rollout, floor 0.58)


def slowed(owner: object, name: str, seconds: float) -> Callable[..., object]:
    """``owner.name`` with a sleep of ``seconds`` before every call."""
    original = getattr(owner, name)

    def slow(*args: object, **kwargs: object) -> object:
        time.sleep(seconds)
        return original(*args, **kwargs)

    return slow


def stretched(owner: object, name: str, factor: float) -> Callable[..., object]:
    """``owner.name`` taking ``factor`` times as long as it does: after every call, a sleep
    of ``factor - 1`` times the call's own time, so the slowdown holds however loaded the
    machine is (a fixed sleep vanishes beside a call that contention has made slow)."""
    original = getattr(owner, name)

    def slow(*args: object, **kwargs: object) -> object:
        start = time.perf_counter()
        result = original(*args, **kwargs)
        time.sleep((factor - 1) * (time.perf_counter() - start))
        return result

    return slow


def test_a_slower_environment_step_fails_the_bare_rollout_floor(monkeypatch) -> None:
    monkeypatch.setattr(EpisodeBatch, "step", slowed(EpisodeBatch, "step", 0.05))
    ratio, _ = test_env_speed.measure_against_bare_rollout(steps=5, rounds=1)
    assert ratio.best < test_env_speed.ROLLOUT_FLOOR


def test_a_slower_vector_env_fails_the_async_vector_env_floor(monkeypatch) -> None:
    # BatchedTaskEnv.step is ours alone: AsyncVectorEnv's workers step TaskEnv.
    monkeypatch.setattr(BatchedTaskEnv, "step", slowed(BatchedTaskEnv, "step", 0.05))
    ratio, _ = test_env_speed.measure_against_async(steps=5, rounds=1)
    assert ratio.best < test_env_speed.ASYNC_FLOOR


def test_a_slower_evaluation_fails_its_floor(monkeypatch) -> None:
    import rxr_bench.protocols as protocols

    # observe() is evaluation's alone: the baseline steps the batch without observing.
    monkeypatch.setattr(protocols.EpisodeBatch, "observe",
                        slowed(protocols.EpisodeBatch, "observe", 0.06))  # fmt: skip
    ratio, _ = test_evaluation_speed.measure(steps=10, rounds=1)
    assert ratio.best < test_evaluation_speed.FLOOR


def test_slower_ppo_updates_fail_the_env_alone_floor(monkeypatch) -> None:
    # Updates are 3-7% of a training iteration, so even a 10x update left 0.56 against the
    # floor of 0.52 on the CI machine (December 25): each update here instead waits twice
    # as long as training has run so far, which makes training 3x slower on any machine.
    monkeypatch.setattr(test_ppo_speed, "ITERATIONS", 1)
    train, update = PPOTrainer.train, PPOTrainer.update
    started: list[float] = []

    def timed_train(self: PPOTrainer, *args: object, **kwargs: object) -> None:
        started.append(time.perf_counter())
        train(self, *args, **kwargs)  # type: ignore[arg-type]

    def padded_update(self: PPOTrainer, *args: object, **kwargs: object) -> None:
        update(self, *args, **kwargs)  # type: ignore[arg-type]
        time.sleep(2.0 * (time.perf_counter() - started[-1]))

    monkeypatch.setattr(PPOTrainer, "train", timed_train)
    monkeypatch.setattr(PPOTrainer, "update", padded_update)
    figures = test_ppo_speed.measure_training(rounds=1)
    assert figures["to_env"].best < test_ppo_speed.ENV_FLOOR  # type: ignore[union-attr]


def test_a_slower_environment_fails_the_ppo_bare_physics_floor(monkeypatch) -> None:
    # the environment slowed inside training only: the bare rollout shares none of it
    monkeypatch.setattr(test_ppo_speed, "ITERATIONS", 1)
    monkeypatch.setattr(test_ppo_speed, "_env_alone", lambda: 1.0)  # not under test here
    monkeypatch.setattr(EpisodeBatch, "step", stretched(EpisodeBatch, "step", 5.0))
    figures = test_ppo_speed.measure_training(rounds=1)
    assert figures["to_bare"].best < test_ppo_speed.BARE_FLOOR  # type: ignore[union-attr]


def test_a_slower_update_fails_the_plain_torch_floor(monkeypatch) -> None:
    monkeypatch.setattr(PPOTrainer, "_update", stretched(PPOTrainer, "_update", 5.0))
    ratio, _ = test_ppo_speed.measure_update(rounds=1)
    assert ratio.best < test_ppo_speed.UPDATE_FLOOR


def test_a_slower_mujoco_step_fails_its_floor(monkeypatch) -> None:
    from rxr_bench_plugins.simulators.mujoco_backend import MujocoSimulator

    monkeypatch.setattr(MujocoSimulator, "_profile", slowed(MujocoSimulator, "_profile", 0.03))
    ratio, _ = test_simulator_speed.measure(rounds=2)
    assert ratio.best < test_simulator_speed.FLOOR


def test_a_slower_pybullet_step_fails_its_floor(monkeypatch) -> None:
    from rxr_bench_plugins.simulators.pybullet_backend import PybulletSimulator

    monkeypatch.setattr(PybulletSimulator, "_step", stretched(PybulletSimulator, "_step", 3.0))
    ratio, _ = test_pybullet_speed.measure(rounds=1)
    assert ratio.best < test_pybullet_speed.FLOOR


def test_a_slower_expansion_fails_the_grrt_physics_floor(monkeypatch) -> None:
    monkeypatch.setattr(Grower, "expand", stretched(Grower, "expand", 3.0))
    ratio, _ = test_tree_speed.measure_against_physics(rounds=1)
    assert ratio.best < test_tree_speed.PHYSICS_FLOOR

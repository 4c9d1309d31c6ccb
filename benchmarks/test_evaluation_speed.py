"""An evaluation episode against the batched environment stepping the same actions.

Evaluation runs the deterministic policy from the evaluation set with per-episode
bookkeeping (returns, drops, held time); the baseline steps the same batch with the same
precomputed actions and nothing else. The ratio is what the bookkeeping and the policy's
forward passes cost.
"""

from __future__ import annotations

import numpy as np
import torch

from benchmarks.conftest import Ratio, interleaved_times, short, verdict
from rxr_bench.budgets import get_budget
from rxr_bench.envs import EpisodeBatch, build_parts
from rxr_bench.evaluation.evalset import build_eval_set
from rxr_bench.protocols import EpisodePlan, run_episodes
from rxr_bench.training.ppo import ActorCritic, PPOConfig

FLOOR = 0.65
"""Short mode (CI), three runs: best 0.86-0.91 (rounds 0.83-0.94); 0.75 of the lowest best."""


class ActionLog:
    """Fed like a recorder: keeps the batched actions of every step."""

    def begin(self, label, states, goals, readout) -> None:
        self.actions: list[np.ndarray] = []

    def step(self, readout, actions, active, ended) -> None:
        self.actions.append(np.array(actions))

    def end(self, outcomes, dt) -> None:
        pass


def measure(steps: int, rounds: int = 2, benchmark=None) -> tuple[Ratio, dict[str, float]]:
    torch.set_num_threads(1)
    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 2}, None)
    try:
        eval_set = build_eval_set(sim, task, "cube", get_budget("smoke"))
        probe = EpisodeBatch(task, sim, 1)
        torch.manual_seed(0)
        net = ActorCritic.create(probe.observation_space.shape[0], probe.critic_size, 15,
                                 PPOConfig())  # fmt: skip

        def policy(obs: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return net.actor.mean_action(torch.from_numpy(obs)).numpy()

        plan = EpisodePlan(horizon=steps)
        n = len(eval_set)
        taken = ActionLog()
        run_episodes(policy, task, sim, eval_set, plan, taken)  # the actions evaluation takes

        def evaluation() -> None:
            run_episodes(policy, task, sim, eval_set, plan)

        def bare() -> None:  # the same physics: the same start states and actions
            batch = EpisodeBatch(task, sim, n)
            batch.reset(np.arange(n), np.random.default_rng(0), states=eval_set.states,
                        goals=eval_set.goals)  # fmt: skip
            for action in taken.actions:
                batch.step(action)

        times_eval, times_bare = interleaved_times([evaluation, bare], rounds)
        if benchmark is not None:
            benchmark.pedantic(evaluation, rounds=1, iterations=1)
        return Ratio.of(times_eval, times_bare), {
            "evaluation_s": min(times_eval), "bare_s": min(times_bare),
            "steps": len(taken.actions),
        }  # fmt: skip
    finally:
        sim.close()


def test_evaluation_episode_against_the_environment(benchmark) -> None:
    ratio, figures = measure(20 if short() else 60, 2 if short() else 4, benchmark)
    benchmark.extra_info.update(ratio=ratio.best, **figures)
    print(f"\nevaluation episodes {figures}: {verdict('against env alone', ratio, FLOOR)}")
    assert ratio.best >= FLOOR

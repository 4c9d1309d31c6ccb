"""rxr (no pre-training) trained for STEPS from the small budget's rxr_tree resets (seed 0), then
its deterministic policy scored on 32 of those resets and on the cube's evaluation set.

With ``--anchor K`` the environment interprets actions as setpoint offsets from the
episode's start setpoints instead of setpoint changes: the setpoints become ``start + K * a``
(so a constant action error is a constant offset, not a drift that grows every step), and
the policy and critic see ``(setpoint - start) / K`` where they saw the setpoint. The change
is made here, around the real environment, for this experiment only; the benchmark's
actions stay setpoint changes (docs/learning.md, "Why the policies are brittle").

Since gait v4 and suite 0.3 (December 22) the benchmark itself observes joints relative to
the episode's start and trains with ``pose_penalty`` 4.5, the symmetric actor and
``init_std`` 0.1, which rows AA1-AA7 of docs/learning.md made here with ``--relative --pose
4.5 init_std=0.1 finger_symmetry=true``: on the current code ``--relative`` changes nothing
(it recomputes the same offsets) and ``--pose W`` comes on top of PPO's own ``pose_penalty``
(``pose_penalty=0`` as a ``KEY=VALUE`` turns that off). The rows before v4 are reproduced by
this script at the commit they were measured at (07fd940 for rows AA).

With ``--leak L`` (below 1) actions stay setpoint changes, but every step also pulls the
setpoints a fraction 1 - L of the way back to their start (see ``leak_setpoints``).

With ``--relative`` actions stay the benchmark's setpoint changes and only what the policy
and the critic see changes: ``q - start`` and ``setpoint - start`` where they saw ``q`` and the
setpoint, so every episode begins from the same joint inputs, whatever its grasp. With
``--pose W`` training's reward (never an evaluation's) is less ``W`` times the mean squared
distance of the setpoints from their start (HORA's hand-pose penalty, about the start grasp
instead of one canonical pose). With ``--cap P`` training's reward (never an evaluation's) caps
the gait task's per-step penalties at ``P`` instead of its ``PENALTY_CAP`` (0.2, the alive
bonus), and a drop forfeits ``P`` per remaining step, as the task's drop rule does with its
cap: a step that pushes the object into the palm and links (many non-fingertip contacts,
drift beyond 1 cm) then costs ``P - 0.2`` net where it cost nothing.

With ``--gravity F`` the tree resets are trained under a gravity curriculum, as ``gc`` trains
its fixed grasp: gravity rises linearly from 0 to full over the first ``F`` of the steps and
stays full for the rest (the evaluations run at full gravity, as always).

With ``--jitter R`` training draws only the resets that also hold through two 10-s draws of
setpoints redrawn every control period with std ``R`` rad (``common.jitter_check``), and the
policy is scored on an evaluation set drawn from the evaluation trees' states that pass the
same check, besides evaluation set v3 (``--eval-jitter R`` scores there without narrowing the
resets: the baseline of the same comparison).

With ``--obs-noise S`` training's policy sees the joint angles and setpoints with Gaussian
noise of std ``S`` rad added afresh every step (the hand, the reward and the critic see the
true ones; scoring sees them noiseless), so the policy cannot key on the exact joint configuration
of the training tree's grasps. With ``--envs N`` training steps ``N`` copies of
``2048 / N`` steps per PPO iteration instead of 16 of 128 (the same batch, more resets).

python docs/measurements/short_runs.py STEPS [--anchor K | --leak L | --relative] [--pose W]
    [--cap P] [--gravity F] [--jitter R] [--eval-jitter R] [--obs-noise S] [--envs N]
    [--seed S] [KEY=VALUE ...]  (--ppo)
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from common import hold, jitter_check, keep_robust, parts, summary, training_source

from rxr_bench import envs
from rxr_bench.budgets import get_budget
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.evaluation.evalset import EvalSet, build_eval_set
from rxr_bench.simulator import STANDARD_GRAVITY
from rxr_bench.task import ACTION_SCALE
from rxr_bench.training.ppo import ActorCritic, PPOTrainer, deterministic
from rxr_bench.training.ppo_config import ppo_config, ppo_overrides
from rxr_bench.training.validation import Validator

TRAINING = {"pose": 0.0, "obs_noise": 0.0}
"""The training-only pose penalty's weight and observation noise; main() sets them to 0
before scoring."""


def start_relative(
    step_action, scale: float, joints_too: bool = False, offsets: bool = True
) -> None:
    """Patch every EpisodeBatch: it keeps each episode's start setpoints, turns the policy's
    actions (clipped to the action space) into the setpoint changes the benchmark's step
    takes with ``step_action(batch, actions)``, and shows the policy and the critic
    ``(setpoint - start) / scale`` where they saw the setpoint (and, with ``joints_too``,
    ``q - start`` where they saw ``q``; with ``offsets`` false they see what they did). A
    pose penalty (``TRAINING``) comes off the reward of every step while it is set."""
    batch_class = envs.EpisodeBatch
    reset, step = batch_class.reset, batch_class.step
    observe, critic_observe = batch_class.observe, batch_class.critic_observe

    def patched_reset(self, index, rng, states=None, goals=None):
        reset(self, index, rng, states, goals)
        if not hasattr(self, "start"):
            self.start = self.readout.target.copy()
        self.start[index] = self.readout.target[index]

    def patched_step(self, actions):
        actions = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        rewards, info = step(self, step_action(self, actions))  # no reset within a step
        if TRAINING["pose"]:
            offset = ((self.readout.target - self.start) ** 2).mean(-1)
            rewards = rewards - TRAINING["pose"] * offset
        return rewards, info

    def with_offsets(function):
        def wrapped(self):
            observation = function(self)
            if offsets and hasattr(self, "start"):
                observation[:, 15:30] = (self.readout.target - self.start) / scale
                if joints_too:
                    observation[:, :15] = (self.readout.q - self.start) / scale
            return observation

        return wrapped

    batch_class.reset, batch_class.step = patched_reset, patched_step
    batch_class.observe = with_offsets(observe)
    batch_class.critic_observe = with_offsets(critic_observe)
    batch_class.check_actions = lambda self, actions: np.asarray(actions, dtype=float)


def anchor_actions(reach: float) -> None:
    """Actions as offsets of up to ``reach`` rad from the start setpoints."""

    def step_action(batch, actions):
        wanted = batch.start + reach * actions
        return (wanted - batch.readout.target) / ACTION_SCALE

    start_relative(step_action, reach)


def leak_setpoints(leak: float) -> None:
    """Setpoint changes that also pull the setpoints back towards the episode's start: each
    step ``setpoint = start + leak * (setpoint - start) + ACTION_SCALE * a`` (1 = the
    benchmark's setpoint changes), so a constant action error settles at ``ACTION_SCALE * e
    / (1 - leak)`` instead of growing; the policy and critic see ``setpoint - start``."""

    def step_action(batch, actions):
        pulled = batch.start + leak * (batch.readout.target - batch.start)
        return (pulled - batch.readout.target) / ACTION_SCALE + actions

    start_relative(step_action, 1.0)


def noisy_observations(std: float) -> None:
    """Patch every EpisodeBatch: while ``TRAINING["obs_noise"]`` is set, the joint angles and
    setpoints (the policy observation's first 30 inputs) carry Gaussian noise of std ``std``
    rad, drawn afresh on every call."""
    rng = np.random.default_rng(12345)
    TRAINING["obs_noise"] = std
    batch_class = envs.EpisodeBatch

    def with_noise(function):
        def wrapped(self):
            observation = function(self)
            if TRAINING["obs_noise"]:
                noise = rng.normal(size=(len(observation), 30)) * TRAINING["obs_noise"]
                observation[:, :30] += noise.astype(observation.dtype)
            return observation

        return wrapped

    batch_class.observe = with_noise(batch_class.observe)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("steps", type=int)
    parser.add_argument("--anchor", type=float, default=0.0)
    parser.add_argument("--leak", type=float, default=1.0)
    parser.add_argument("--relative", action="store_true")
    parser.add_argument("--pose", type=float, default=0.0)
    parser.add_argument("--cap", type=float, default=0.0)
    parser.add_argument("--gravity", type=float, default=0.0)
    parser.add_argument("--jitter", type=float, default=0.0)
    parser.add_argument("--eval-jitter", type=float, default=0.0)
    parser.add_argument("--obs-noise", type=float, default=0.0)
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0, help="training seed (resets stay seed 0's)")
    parser.add_argument("ppo", nargs="*")
    args = parser.parse_intermixed_args()
    if args.anchor > 0:
        anchor_actions(args.anchor)
    elif args.leak < 1:
        leak_setpoints(args.leak)
    elif args.relative or args.pose:
        start_relative(lambda batch, actions: actions, 1.0, args.relative, args.relative)
    TRAINING["pose"] = args.pose
    if args.obs_noise > 0:
        noisy_observations(args.obs_noise)
    overrides = ppo_overrides(args.ppo)
    torch.manual_seed(args.seed)
    task, sim = parts()
    gait = sys.modules[type(task).__module__]
    cap = gait.PENALTY_CAP
    if args.cap:
        gait.PENALTY_CAP = args.cap
    budget = get_budget("small")
    source = training_source(sim)
    if args.jitter > 0:
        before = keep_robust(source, sim, jitter_check(args.jitter))
        print(f"jitter {args.jitter}: {len(source.reset_states)} of {before} resets")
    if args.gravity > 0:
        ramp = args.gravity * args.steps
        source.gravity = lambda steps: STANDARD_GRAVITY * min(1.0, max(0, steps) / ramp)
    batch = envs.EpisodeBatch(task, sim, args.envs, "down", source, args.seed)
    env = RxrTorchEnv(batch, source, seed=args.seed, schedule_steps=args.steps)
    config = ppo_config(overrides)
    net = ActorCritic.for_batch(batch, config)
    checkpoint = Path(tempfile.mkdtemp()) / "checkpoint.pt"
    rollout = 2048 // args.envs
    trainer = PPOTrainer(env, net, config, args.steps, rollout, 4, 1024, args.seed, checkpoint)
    started = time.time()
    trainer.train()
    returns = [row["mean_return"] for row in trainer.curve]
    eighth = max(1, len(returns) // 8)
    means = [round(float(np.nanmean(returns[i : i + eighth])), 1)
             for i in range(0, len(returns), eighth)]  # fmt: skip
    TRAINING["pose"] = TRAINING["obs_noise"] = 0.0
    gait.PENALTY_CAP = cap
    print(f"seed {args.seed} anchor {args.anchor} leak {args.leak} relative {args.relative} "
          f"pose {args.pose} cap {args.cap or cap} gravity {args.gravity} jitter {args.jitter} "
          f"obs noise {args.obs_noise} envs {args.envs} "
          f"{overrides}: {time.time() - started:.0f} s; "
          f"training return by eighths {means}")  # fmt: skip
    states = source.states()
    pick = np.sort(np.random.default_rng(5).choice(len(states), 32, replace=False))
    goals = np.tile([1.0, 0.0, 0.0, 0.0], (32, 1))
    own = Validator(task, sim, EvalSet("gait", "cube", "mujoco", states[pick], goals, "", 0))
    evaluation = Validator(task, sim, build_eval_set(sim, task, "cube", budget))
    scores = [("own resets", own), ("evaluation set", evaluation)]
    if args.jitter > 0 or args.eval_jitter > 0:
        check = jitter_check(args.eval_jitter or args.jitter)
        robust = build_eval_set(sim, task, "cube", budget, also=check)
        scores.append((f"jitter-robust set {robust.digest[:16]}", Validator(task, sim, robust)))
    policy = deterministic(net)
    for name, score in scores:
        print(f"  {name} (return / drop / rotation): trained {summary(score(policy, 0))}, "
              f"hold {summary(score(hold, 0))}")  # fmt: skip


if __name__ == "__main__":
    main()

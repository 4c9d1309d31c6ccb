"""PPO's hyper-parameters, in one place with their reasons, and ``--ppo`` overrides.

Torch-free, so the command line checks overrides before loading torch. A run records the
configuration it trained with (``config.json``: ``ppo``); one trained with overrides records
them in its request too, and a leaderboard keeps it out of the default's column.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from rxr_bench.errors import UsageError

LR_RANGE = (1e-6, 1e-2)
"""Bounds of the adaptive learning rate (rl_games' hand configurations)."""


@dataclass(frozen=True)
class PPOConfig:
    hidden: tuple[int, ...] = (256, 256)
    """Two hidden layers of 256: the usual size for 15-joint hands (OpenAI, HORA use more).
    HORA's 512, 256, 128 gave the U -1.63 on average over seeds 0-2 (the default -2.93),
    with more drops, and the cube's seed 0 +15.67 (+17.16): not kept (docs/learning.md,
    rows AH5, AH6)."""
    learning_rate: float = 3e-4
    """1e-4 learned the grasp more slowly: cube seed 0 +0.89 / drop 0.31 on the evaluation
    set against +17.16 / 0.06, U -2.82 against -2.44 (rows AH7, AH8)."""
    gamma: float = 0.99
    """An effective horizon of ~100 steps (10 s at 10 Hz), half of a 20-s gait episode
    (0.995 dropped 94 % of evaluation episodes, row G)."""
    lmbda: float = 0.95
    clip_epsilon: float = 0.2
    """0.1 on the U: -4.76 / drop 0.28 against -2.44 / 0.12 (row AH10)."""
    entropy_coeff: float = 0.0
    """No entropy bonus: the state-independent log std is learned and starts at INIT_STD."""
    critic_coeff: float = 0.5
    max_grad_norm: float = 1.0
    init_std: float = 0.1
    """Initial action std: a tenth of the action range, 0.015 rad of setpoint per step.
    With more, a policy learns through noise that moves the grasp's setpoints far more
    than the evaluation's noiseless execution ever does: with the start-relative
    observation, the pose penalty and the finger symmetry (seed 0), 0.1 gave +10.93 /
    drop 0.00 on evaluation set v3 and 0.3 +4.53 / 0.12 (docs/learning.md rows AA1, AA7);
    without them, 0.2 evaluated worse than 0.5, the earlier default (row C). 0.05 on the
    U: -3.43 / drop 0.22 against -2.44 / 0.12 (row AH9)."""
    final_std: float = 0.0
    """When above 0, the action std is not learned but follows a schedule from ``init_std``
    at the first PPO step to this at the last (geometric), so the mean action is last
    optimised for the near-noiseless execution it is evaluated with. 0 = learned std. Off:
    0.05 scored -17.3 / -14.8 / -18.4 on evaluation set v3 against the main job's -10.5 /
    -10.2 / -12.7 (seeds 0-2, docs/learning.md row X1). With the gait task's ``setpoints``
    and no pose penalty, 0.03 turned a rotation the noisy policy made in training (row AJ2:
    0.18 rad/s sampled, 0.02 deterministic) into one the mean action makes (row AJ4: 0.27
    rad/s from the start grasp), still below ``hold`` on the evaluation set; seed 2 gaited
    too (0.27 rad/s), seed 1 did not (0.005), and the three dropped 0.28-0.44 of the
    evaluation states (row AJ5)."""
    obs_clip: float = 5.0
    actor_output_gain: float = 0.01
    """Scale of the actor's last layer at initialisation (its bias starts at 0), so the
    untrained mean action is ~0: training starts from holding still, the one policy that
    keeps every evaluation state (CleanRL's 0.01). With PyTorch's default initialisation
    the untrained mean moved every setpoint by ~0.1 rad per step, and the policy first had
    to unlearn drifting the grasp apart: rxr, cube, small budget, seed 0: evaluation return
    -22.5 and drop rate 0.91 with the default, -8.4 and 0.44 with 0.01 (docs/learning.md)."""
    kl_target: float = 0.0
    """Adaptive learning rate (rl_games' schedule): after each epoch the rate is divided by
    1.5 when the mean approximate KL exceeded twice this, multiplied by 1.5 when it fell
    below half of it, within LR_RANGE. 0 = a fixed rate. Off: with 0.016 (and lr 1e-3, or
    with value clipping) no better than without (docs/learning.md, rows E and H); 0.016 at
    suite 0.3 on the U, -4.82 / drop 0.22 against -2.44 / 0.12 (row AH2)."""
    value_clip: float = 0.0
    """Clip the value update to this distance from the collected value (0 = off). Off: 0.2
    on the U, -3.44 / drop 0.22 against -2.44 / 0.12 (row AH4)."""
    reward_scale: float = 1.0
    """Rewards are multiplied by this before GAE and the value loss (the critic learns
    scaled returns; curves and evaluations report the task's own). 1: 0.1 dropped 88 % of
    evaluation episodes against 44 % (row F)."""
    action_penalty: float = 0.0
    """Training-only shaping: each step's reward less this times the mean squared action
    (the action clipped to the action space); evaluations score the task's reward. A/B
    (docs/learning.md rows N, O): on rxr, seed 0, 0.5 gave -12.2 / drop 0.34 and 2.0 gave
    -30.8 / 0.91, against -8.4 / 0.44 without: off."""
    effort_penalty: float = 0.0
    """Training-only shaping: each step's reward less this times the mean squared setpoint
    error (setpoint minus joint angle, rad^2) after the step, the effort the position servos
    push with (HORA penalises torque the same way). Without it, policies park most setpoints
    at their joint limits, where clipping absorbs the exploration noise (10 of 15 at the
    main job's drops, docs/learning.md)."""
    pose_penalty: float = 4.5
    """Training-only shaping: each step's reward less this times the mean squared distance
    (rad^2) of the setpoints from the episode's start (the step's ``pose_offset``), HORA's
    hand-pose penalty (0.3 x the sum over its 16 joints; 4.5 x the mean over 15 is 0.3 x
    the sum) about the start grasp instead of one canonical pose: a policy that wanders
    from the grasp it was given pays for it before the grasp fails. Evaluations score the
    task's reward. With it, the start-relative observation and the symmetry, five seeds of
    rxr averaged +9.83 with drop 0.03 on evaluation set v3; with 1.0 instead, seed 0 gave
    +2.95 / 0.16 (docs/learning.md rows AA1, AA4; without any pose penalty or symmetry,
    -12.85 / 0.44, row Y3). It holds policies near their grasp: the main job's three seeds
    turn the cube 0.3 rad per evaluation episode (docs/learning.md, "gait v4"). It also holds
    sgs's seed 2 at its grasps: at 1M steps it turns the cube 0.001 rad/s with the penalty
    and gaits at 0.347 rad/s without it (docs/learning.md rows AI4, AI6); the default is
    what rxr, the main job's method, measured best with."""
    pose_decay: float = 0.0
    """The pose penalty falls linearly over training by this fraction of itself: its weight
    is ``pose_penalty x (1 - pose_decay x progress)``, progress the fraction of the run's
    steps done (1: from ``pose_penalty`` at the first step to 0 at the last), so a policy
    that has learned to keep its grasp may then leave it to re-grasp. 0: constant. Off:
    at 1, rxr_ipt's seeds 0-2 returned -7.61 on average on the evaluation set against
    +0.78 at 0 and dropped 0.29 of its states against 0.12; seed 0 turned the cube at
    0.099 rad/s from the start grasp by loosening the grasp to fewer than three fingertips,
    seeds 1 and 2 at 0.023 and 0.011 (0.011 and 0.008 at 0); 0.5 and 0.75 did no better,
    nor did rxr at 1 (docs/learning.md, rows AB5-AB10)."""
    pose_rise: float = 0.0
    """The pose penalty rises from 0 at the first step to its full weight at this fraction of
    the run's steps (linearly), and stays there: a gait can appear before the penalty holds
    the fingers near the grasp, as it does not when the penalty is on from the start
    (docs/learning.md rows AI4, AK2). 0: the full weight from the start. Multiplies
    ``pose_decay``'s schedule. Off: at 1 (rxr, setpoints observed, seed 0) the turning of
    the run's first quarter went as the weight grew (0.78 rad per training episode, then
    0.47, 0.21, 0.07), and the policy held as with the full weight: +8.32 / drop 0.09 on
    the evaluation set, 0.002 rad/s from the start grasp (row AK4)."""
    rotation_gain: float = 0.0
    """Training-only shaping: each step's reward plus this times the step's rotation rate
    about +z, clipped to 0.6 rad/s (the gait reward's own term, so 2 weighs rotation three
    times as much in training; ``rxr_bench.training.ppo.rotation_rate``). Evaluations score
    the task's reward. Off: gain 2 on rxr_ipt and 4 on rxr (seed 0) turned the cube 1.5
    times as much and dropped 0.28 and 0.22 of the evaluation states against 0.19 and 0.03
    (docs/learning.md, rows AB2, AB3)."""
    pose_common: bool = False
    """The pose penalty measures the fingers' common motion instead of every joint's: the
    mean squared offset from the start of the five fingers' average setpoints, joint by
    joint (the step's ``pose_common``, :mod:`rxr_bench.envs.pose`). Turning the object in
    the grasp moves all fingers together and pays it; moving one finger to a new contact
    while the others hold (a gait's re-grasp) mostly does not, so a policy that wants the
    rotation back without the penalty must re-grasp, not just twist. Off: on rxr_ipt
    (seed 0) it returned -7.87 / drop 0.31 against -2.24 / 0.19 and turned 0.38 rad per
    episode against 0.30 (docs/learning.md, rows AB1, AB4)."""
    finger_symmetry: bool = True
    """The actor exactly equivariant under the hand's 5-fold rotation about the palm axis
    (``Task.finger_rotation``: fingers relabelled cyclically, an exact symmetry of the
    physics and the gait reward), by averaging its output over the five turns of the
    observation. A state another tree grew with finger 2 where the training tree used
    finger 0 is then the same state to the policy. Tasks whose observation the turn
    changes otherwise (an orientation or goal quaternion: reorient, g2r) have no such
    symmetry and train an unconstrained actor. On: without it, row AA1's configuration
    (seed 0) fell from +10.93 / drop 0.00 to -14.60 / 0.34 (row AA2); alone, on the
    absolute observation, it was within seed noise (row Z3)."""
    setpoint_noise: float = 0.0
    """Std (rad) of Gaussian noise on the joint setpoints the actor observes in training
    (one draw per copy and step, the same on the start-relative and the absolute setpoint
    inputs; the critic and evaluation see them exact), observation noise as the field's
    hand PPO uses it. Meant for the policies that observe the absolute setpoints
    (``--task-option setpoints=true``) and drop the pinches, whose setpoints they misread
    (docs/learning.md, tenth session). 0: off. On AJ4's configuration 0.1 and 0.2 lost the
    gait and dropped more (drop 0.56 and 0.50 against 0.28, every pinch; rows AM1, AM2)."""
    action_limit: float = 1.0
    """Largest magnitude of the actor's mean action (a fraction of the action space). 1:
    0.4 (the real hand's 0.6 rad/s) was worse (row D), and at suite 0.3 it still is on the
    cube (+9.38 against +17.16, seed 0) and within noise on the U (-1.75 / drop 0.16
    against -2.44 / 0.12; rows AH1, AH3)."""


POSITIVE = {"learning_rate", "gamma", "lmbda", "init_std", "obs_clip", "reward_scale",
            "action_limit", "actor_output_gain", "clip_epsilon", "max_grad_norm"}  # fmt: skip
FRACTIONS = {"gamma", "lmbda", "action_limit", "pose_decay", "pose_rise"}


def _in_range(key: str, value: float) -> bool:
    if not math.isfinite(value) or value < 0 or (key in POSITIVE and value == 0):
        return False
    return not (key in FRACTIONS and value > 1)


def ppo_overrides(pairs: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` pairs as typed PPOConfig fields that differ from the defaults
    (``hidden`` as comma-separated widths, e.g. ``hidden=512,256,128``)."""
    defaults = PPOConfig()
    kinds = {f.name: type(getattr(defaults, f.name)) for f in fields(PPOConfig)}
    changes: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep:
            raise UsageError(f"--ppo {pair!r} must be KEY=VALUE")
        if key not in kinds:
            raise UsageError(f"unknown PPO field {key!r}; valid: {', '.join(kinds)}")
        try:
            if key == "hidden":
                value: Any = tuple(int(width) for width in text.split(","))
                if not value or min(value) < 1:
                    raise ValueError(text)
            elif kinds[key] is bool:
                value = {"true": True, "1": True, "false": False, "0": False}[text.lower()]
            else:
                value = kinds[key](text)
        except (ValueError, KeyError):
            kind = "comma-separated positive widths" if key == "hidden" else kinds[key].__name__
            raise UsageError(f"PPO field {key!r} expects {kind}, got {text!r}") from None
        if key != "hidden" and not _in_range(key, value):
            low = "above 0" if key in POSITIVE else "at least 0"
            high = " and at most 1" if key in FRACTIONS else ""
            raise UsageError(f"PPO field {key!r} must be finite, {low}{high}; got {text!r}")
        if value != getattr(defaults, key):
            changes[key] = value
    return changes


def ppo_config(overrides: dict[str, Any] | None = None) -> PPOConfig:
    """The defaults with ``overrides`` (as recorded: ``hidden`` may be a list)."""
    values = dict(overrides or {})
    if "hidden" in values:
        values["hidden"] = tuple(values["hidden"])
    return PPOConfig(**values)

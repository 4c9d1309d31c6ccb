"""Finger-gaiting: rotate the object about the hand's z axis (paper sec. 5.1).

Reward per control step (0.1 s) over a 20-s episode, the paper's terms plus what keeps a
grasp worth holding:

    r = W_ROTATION * clip(dpsi, -ROTATION_CLIP, ROTATION_CLIP) / dt     rotation about +z
      + ALIVE * 1[>= 3 fingertips touch]                                 holding pays
      - min(PENALTY_CAP,                                                 penalties, capped:
            W_VELOCITY * |v_object|                                      translation
          + W_DRIFT * max(0, |p - p_0| - DRIFT_FREE)                     drift from start
          + W_NON_TIP * min(non-fingertip contacts, 3))                  palm / link touches
    and, on the step that drops the object (the episode ends), instead
        DROP_PENALTY - PENALTY_CAP * (steps the episode had left)

so dropping always costs more than staying, however the grasp is doing: staying costs at
most PENALTY_CAP per step (and earns the rotation), dropping forfeits that much for every
remaining step and 10 more.

Version 4 (this): the policy observes its joints relative to the episode's start. The
observation is ``[q - s0, q_setpoint - s0, contacts]``, ``s0`` the setpoints the episode
started from (the reward is version 3's). Every episode then begins from the same setpoint
inputs (zero) whatever its grasp, so what a policy learns from the training tree's grasps
is a motion about the start, not a map keyed on one tree's exact joint configurations,
which the evaluation trees' grasps do not share (docs/learning.md, rows Y and AA: with
absolute joints the best of these configurations dropped 34 % of evaluation states).

Version 3: what one episode ranks is gaiting's. Within one episode the task ranks
dropping < holding still < the best in-grasp twist (turn as far as the fingers reach, about
2 rad, then hold) < sustained rotation at the real hand's speed (0.25-0.44 rad/s) with
re-grasps (tests/test_tasks.py scores synthetic sequences of each, and rollouts recorded on
the simulator). Two changes from version 2 make the last step of that ranking decisive:

- episodes last 20 s instead of 10 s. A twist earns a fixed amount (the fingers' reach,
  ~2 rad, measured: 1.94 rad on the cube) however long the episode; sustained rotation
  earns in proportion to time. At 10 s, gaiting at 0.2 rad/s earned what the twist did and
  at 0.25 rad/s 29 % more rotation reward; at 20 s gaiting at 0.25 rad/s earns 2.6 times the
  twist's rotation reward (5 rad against 1.94), so re-grasping is what the episode pays for;
- the rotation rate is rewarded up to 0.6 rad/s (was 1 rad/s): above the real hand's
  fastest turn (0.44 rad/s), so no real-hand gait is clipped, and a flick that turns the
  object faster than a gait ever would (the brittle twists the version 2 policies learned)
  earns nothing extra for the risk it takes.

Version 2: penalties capped and the drop forfeits the remaining steps. Version 1 paid
a flat -10 on a drop with uncapped penalties; measured with a random policy of the initial
action noise on the cube, the drift penalty alone averaged -0.25 per step against +0.15 of
alive bonus, so ending an episode early paid, and PPO learned to drop the object sooner
(training episodes shortened from 45 to 11 steps over 98k steps while the return rose).

Checked against a prototype's failure modes (tests/test_tasks.py replays each):
- "twist ~1 rad then crash paid more than holding on": a 1 rad twist earns at most 10, then
  the drop costs 10 and forfeits the alive bonus of the remaining steps, so over an episode
  holding still (~+40) beats twisting and dropping (~+2), and gaiting beats both;
- "holding still scored worse than twisting because of the drift penalty on slow creep":
  drift within DRIFT_FREE (1 cm) is free, so a grasp that creeps a few millimetres still
  earns the full alive bonus;
- "terminating on any palm or link contact ended >= 88% of episodes within a second": such
  contact is penalised a little per step, never terminal.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rxr_bench.errors import UsageError
from rxr_bench.hand import HAND
from rxr_bench.numeric import finite
from rxr_bench.simulator import Readout
from rxr_bench.task import DROP_PENALTY, MIN_TIPS_FOR_GRASP, EpisodeVars, Task

if TYPE_CHECKING:
    import torch

    from rxr_bench.envs.device_readout import DeviceReadout
    from rxr_bench.envs.resident import DeviceEpisodes

ROTATION_CLIP = 0.06
"""rad per step: rotation rate is rewarded up to 0.6 rad/s (the paper's real hand turned at
0.24-0.44 rad/s), so flicking the object earns no more than turning it steadily."""
W_ROTATION = 1.0
ALIVE = 0.2
"""Per step while at least three fingertips touch: 40 over a 20-s episode, twice what the
best in-grasp twist (~2 rad) earns, so staying in a good grasp pays."""
W_VELOCITY = 2.0
"""Per m/s of object speed: -0.1 at 5 cm/s, the speed of a slipping object."""
DRIFT_FREE = 0.01
W_DRIFT = 20.0
"""Per m of drift beyond 1 cm: -0.2 at 2 cm beyond, as much as the alive bonus."""
W_NON_TIP = 0.1
PENALTY_CAP = 0.2
"""Most the three penalties take per step together: the alive bonus, so a held step never
scores below its rotation term."""
EPISODE_STEPS = 200
"""20 s at 10 Hz: 5-9 rad at the real hand's speed (0.25-0.44 rad/s), 2.6-4.5 times what the
fingers' reach allows without a re-grasp (version 2: 10 s, where a 2-rad twist earned what
gaiting at 0.2 rad/s did). Every reset and evaluation state holds the object this long
under constant setpoints (:mod:`rxr_bench.resets`)."""


MAX_TARGET_SPEED = ROTATION_CLIP / HAND.control_dt
"""Fastest trackable target speed (rad/s): the rotation term's clip per control step."""


class Gait(Task):
    """Options (all off by default, the benchmark's task):

    - ``target_speed`` (rad/s): the paper's change for the real hand, "maintain a desired
      velocity instead of maximising": the rotation term becomes ``target - |w - target|``
      (``w`` the clipped rotation rate), equal to the maximising term up to the target and
      falling beyond it;
    - ``transfer``: train for transfer, the real hand's limits (and the tracking, when a
      target speed is set) switched on one after another (:mod:`rxr_bench.envs.transfer`);
    - ``setpoints``: the policy also observes the absolute joint setpoints
      (``Task.observes_setpoints``), so it can tell a grasp with its fingers rolled toward a
      limit from the start grasp, which the start-relative joints alone cannot
      (docs/learning.md, rows AJ).
    """

    name = "gait"
    version = "4"
    episode_steps = EPISODE_STEPS
    start_relative = True

    def __init__(
        self, target_speed: float = 0.0, transfer: bool = False, setpoints: bool = False
    ) -> None:
        if not 0.0 <= target_speed <= MAX_TARGET_SPEED:
            raise UsageError(
                f"gait target_speed must be within 0..{MAX_TARGET_SPEED:g} rad/s (0 = "
                f"maximise), got {target_speed}"
            )
        self.target_speed = float(target_speed)
        self.transfer = bool(transfer)
        self.observes_setpoints = bool(setpoints)

    def drop_reward(self, episodes: EpisodeVars) -> np.ndarray:
        remaining = np.maximum(self.episode_steps - episodes.steps - 1, 0)
        return DROP_PENALTY - PENALTY_CAP * remaining

    def reward(
        self,
        readout: Readout,
        episodes: EpisodeVars,
        turn: np.ndarray,
        error: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        rate = np.clip(turn, -ROTATION_CLIP, ROTATION_CLIP) / dt
        target = episodes.speed_target
        rotation = W_ROTATION * np.where(target > 0, target - np.abs(rate - target), rate)
        held = readout.tip_contact.sum(axis=-1) >= MIN_TIPS_FOR_GRASP
        speed = np.linalg.norm(finite(readout.object_linvel), axis=-1)
        drift = np.linalg.norm(finite(readout.object_pos - episodes.initial_pos), axis=-1)
        penalty = (
            W_VELOCITY * speed
            + W_DRIFT * np.maximum(0.0, drift - DRIFT_FREE)
            + W_NON_TIP * np.minimum(readout.non_tip_contact, 3)
        )
        reward = rotation + ALIVE * held - np.minimum(penalty, PENALTY_CAP)
        return reward, np.zeros(len(reward), dtype=bool)

    # -- the same in torch, for the resident environment (rxr_bench.envs.resident) ----------
    device_reward_support = True

    def device_drop_reward(self, episodes: DeviceEpisodes) -> torch.Tensor:
        remaining = (self.episode_steps - episodes.steps - 1).clamp(min=0)
        return DROP_PENALTY - PENALTY_CAP * remaining.double()

    def device_reward(
        self, readout: DeviceReadout, episodes: DeviceEpisodes, turn: torch.Tensor, dt: float
    ) -> torch.Tensor:
        import torch

        rate = turn.clamp(-ROTATION_CLIP, ROTATION_CLIP) / dt
        target = episodes.speed_target
        rotation = W_ROTATION * torch.where(target > 0, target - (rate - target).abs(), rate)
        held = (readout.tip_contact.sum(-1) >= MIN_TIPS_FOR_GRASP).double()
        speed = torch.linalg.vector_norm(readout.object_linvel.nan_to_num(), dim=-1)
        drift = torch.linalg.vector_norm(
            (readout.object_pos - episodes.initial_pos).nan_to_num(), dim=-1
        )
        penalty = (
            W_VELOCITY * speed
            + W_DRIFT * (drift - DRIFT_FREE).clamp(min=0.0)
            + W_NON_TIP * readout.non_tip_contact.clamp(max=3)
        )
        return rotation + ALIVE * held - penalty.clamp(max=PENALTY_CAP)

"""The reset-source interface, and the stability check every source and the tree share.

A reset source is built for one simulator and task (``factory(sim, task, seed=..., **options)``)
and hands out start states. Training calls :meth:`ResetSource.observe` with the states the
policy visited (explored restarts use them) and :meth:`ResetSource.gravity` with its step
count (the gravity curriculum uses it).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from rxr_bench.simulator import Simulator
from rxr_bench.task import Task, fallen

HOLD_SECONDS = 2.0
"""Paper: hold the action for 2 s of simulation (1000 steps of 2 ms)."""
HOLD_CHECK_VERSION = "1"
"""Version of what :class:`StabilityCheck` computes (cached hold results carry it)."""
CHECK_CHUNK_PERIODS = 5
"""The hold runs in chunks of this many control periods; a candidate whose object has
dropped by the end of a chunk is rejected without simulating the rest (the result is the
same: MuJoCo and PyBullet states are exact at period boundaries, so chunking changes nothing)."""


class ResetSource(ABC):
    """Where episodes start."""

    name: str = "reset source"

    def __init__(self, sim: Simulator, task: str, seed: int = 0) -> None:
        self.sim, self.task, self.seed = sim, task, seed

    @abstractmethod
    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` start states (n, state_size)."""

    def observe(self, states: np.ndarray) -> None:  # noqa: B027 - optional hook
        """States the policy visited during training (non-terminal ones)."""

    def gravity(self, env_steps: int) -> float | None:
        """Gravity (z, m/s²) to train with after ``env_steps`` steps; None = leave it."""
        return None

    def state_dict(self) -> dict[str, Any]:
        """What training changed in the source (numpy arrays and plain values), saved with
        each checkpoint so a resumed run continues exactly; empty for a source that
        training does not change (the default)."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:  # noqa: B027 - optional hook
        """Restore :meth:`state_dict`."""

    def states(self) -> np.ndarray:
        """The source's whole reset set, where it has a finite one (for statistics)."""
        return self.sample(np.random.default_rng(self.seed), 256)


@dataclass(frozen=True)
class StabilityCheck:
    """The paper's check, plus an optional stricter end-of-hold speed limit, or the episode
    check that start states must pass.

    A state held at its target for ``seconds`` is stable when the object's centre never falls
    below the grasp's drop height at any control period boundary (and, with
    ``speed_limit``, moves slower than that, in m/s, at the end of the hold). With
    ``episode_rule`` the drop is judged by the tasks' own rule instead
    (:func:`rxr_bench.task.fallen`: the centre has moved ``DROP_MARGIN`` down from where the
    state started), so a state that passes holds a whole episode under constant setpoints
    exactly as the task would see it (:func:`episode_check`).

    With ``jitter`` (rad) the setpoints are not held but redrawn every control period about
    the state's own, with that standard deviation (noise that does not accumulate), in
    ``trials`` independent draws; a state passes only if it holds through every draw. The
    noise of a state is drawn from a generator seeded by the state's own bytes, so a state's
    result does not depend on which others it is checked with (hold results are cached per
    node). A state that holds only while its setpoints stand still is one no policy can move
    from (docs/learning.md, "Why the policies are brittle").
    """

    seconds: float = HOLD_SECONDS
    speed_limit: float | None = None
    episode_rule: bool = False
    jitter: float = 0.0
    trials: int = 1

    @property
    def tag(self) -> str:
        """What identifies the check's result (cached hold results are keyed by it)."""
        rule = "episode" if self.episode_rule else "grasp"
        speed = f"-v{self.speed_limit:g}" if self.speed_limit is not None else ""
        noise = f"-j{self.jitter:g}x{self.trials}" if self.jitter > 0 else ""
        return f"{rule}-{self.seconds:g}s{speed}{noise}-c{HOLD_CHECK_VERSION}"

    def periods(self, sim: Simulator) -> int:
        return round(self.seconds / sim.hand.control_dt)

    def run(self, sim: Simulator, states: np.ndarray, early_exit: bool = True) -> np.ndarray:
        """(B,) bool: which states pass. ``early_exit`` stops simulating dropped ones."""
        states = sim.check_states(states)
        if self.jitter <= 0:
            return self._hold(sim, states, None, early_exit)
        periods, joints = self.periods(sim), sim.hand.n_joints
        noise = np.stack([
            np.random.default_rng(list(np.frombuffer(state.tobytes(), dtype=np.uint32)))
            .normal(size=(self.trials, periods, joints)) * self.jitter
            for state in states
        ])  # fmt: skip
        alive = np.ones(len(states), dtype=bool)
        for trial in range(self.trials):
            index = np.flatnonzero(alive)
            if not len(index):
                break
            alive[index] = self._hold(sim, states[index], noise[index, trial], early_exit)
        return alive

    def _hold(
        self, sim: Simulator, states: np.ndarray, noise: np.ndarray | None, early_exit: bool
    ) -> np.ndarray:
        """Hold ``states`` at their setpoints (plus ``noise``, (B, periods, joints), when
        given) for the check's time; (B,) bool: which pass."""
        targets = sim.controller_targets(states)  # no contact solve needed for the hold
        alive = np.ones(len(states), dtype=bool)
        start_height = sim.object_pose(states)[0][:, 2]
        current = states.copy()
        total = remaining = self.periods(sim)
        chunk = CHECK_CHUNK_PERIODS if early_exit else remaining
        while remaining > 0 and alive.any():
            count = min(chunk, remaining)
            index = np.flatnonzero(alive)
            held = np.repeat(targets[index, None], count, axis=1)
            if noise is not None:
                done = total - remaining
                held = held + noise[index, done : done + count]
            result = sim.step(current[index], held)
            heights = np.nan_to_num(sim.object_pose(result.states)[0][..., 2], nan=-np.inf)
            if self.episode_rule:
                fell = fallen(heights, start_height[index, None])  # palm down, as every start
                ok = ~result.diverged & ~np.any(fell, axis=1)
            else:
                ok = ~result.diverged & np.all(heights >= sim.grasp.drop_height, axis=1)
            alive[index] = ok
            current[index[ok]] = result.states[ok, -1]
            remaining -= count
        if self.speed_limit is not None and alive.any():
            index = np.flatnonzero(alive)
            speed = np.linalg.norm(sim.readout(current[index]).object_linvel, axis=-1)
            alive[index] = speed < self.speed_limit
        return alive


def episode_check(task: Task, sim: Simulator) -> StabilityCheck:
    """The check every handed-out start state passes: constant setpoints for the task's whole
    episode, judged by the task's drop rule."""
    return StabilityCheck(task.episode_steps * sim.hand.control_dt, episode_rule=True)

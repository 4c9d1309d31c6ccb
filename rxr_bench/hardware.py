"""Hardware targets: running a trained policy closed loop on a hand, real or stand-in.

A target (a plugin, see ``plugins/hardware/``) owns one hand and its lifecycle:

    connect()              open the bus or build the simulation; nothing moves yet
    home(trial)            move to the start grasp of a trial; returns the first reading
    advance(setpoint)      send new joint setpoints, wait one control period, read back
    stop()                 stop safely (torque off on a real hand); idempotent, always called

and a :class:`TrialMonitor` that counts object revolutions and sees drops (the stand-in's
from its simulated object, a real hand's from the operator or a tracker plugin).

The loop itself (:func:`run_trials`) is the same for every target: the policy sees what a
real hand can sense, ``[q, setpoint, touch]`` (the gait policy observation), so only tasks
whose policy needs no object pose can run on hardware. Actions map to setpoints exactly as in
training (:data:`rxr_bench.task.ACTION_SCALE` per step, clipped to the joint ranges).
"""

from __future__ import annotations

import json
import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from rxr_bench.envs.transfer import SimToRealLimits
from rxr_bench.errors import HardwareError, UsageError
from rxr_bench.hand import HAND, HandSpec
from rxr_bench.task import ACTION_SCALE, Task

TOUCH_THRESHOLD = SimToRealLimits.touch_threshold
"""Newtons: the real hand's fingertips ignore touch below this (paper sec. 6.2)."""


@dataclass(frozen=True)
class HandReading:
    """What a hand senses at one control tick."""

    time: float
    """Seconds since the trial started."""
    q: np.ndarray
    """(15,) joint positions from the encoders (rad)."""
    setpoint: np.ndarray
    """(15,) the last commanded setpoints (rad)."""
    touch: np.ndarray
    """(5,) bool: fingertip force above the touch threshold."""


@dataclass(frozen=True)
class TrialResult:
    """One trial of the revolutions protocol."""

    revolutions: int
    """Whole revolutions about +z before the drop (or the end of the trial)."""
    rotation: float
    """Rotation about +z before the drop (rad); NaN where only revolutions are known."""
    seconds: float
    """Time the object was held, at least one control period (so speeds stay finite)."""
    dropped: bool
    steps: int
    """Control steps run."""
    stopped: str = ""
    """Why a safety check stopped the trial (empty: it ran to a drop or the time limit)."""
    late_periods: int = 0
    """Control periods a real-time target skipped because the loop ran late."""
    bus_ms_mean: float = math.nan
    """Mean time on the servo bus per control period (ms; NaN where there is no bus)."""
    bus_ms_max: float = math.nan

    @property
    def counted_rotation(self) -> float:
        """The rotation (rad), or the whole revolutions' worth where it is unknown."""
        return self.rotation if math.isfinite(self.rotation) else 2 * math.pi * self.revolutions

    @property
    def speed(self) -> float:
        """Mean rotation speed while held (rad/s)."""
        return self.counted_rotation / self.seconds

    def as_dict(self) -> dict[str, float | int | bool | str | None]:
        """JSON-ready: unknown numbers (a rotation only counted, no bus) are null."""
        values = {
            key: None if isinstance(value, float) and not math.isfinite(value) else value
            for key, value in asdict(self).items()
        }
        return {**values, "speed": self.speed}


class SafetyStop(HardwareError):
    """A target's safety check stopped the trial (the hand already made safe)."""


class TrialMonitor(ABC):
    """Counts revolutions and detects the drop during a trial."""

    @abstractmethod
    def begin(self, trial: int) -> None: ...

    @abstractmethod
    def update(self, reading: HandReading) -> bool:
        """Called after every control step; True once the object has dropped."""

    @abstractmethod
    def finish(self, trial: int, steps: int, seconds: float) -> TrialResult: ...


@dataclass(frozen=True)
class TrackedObject:
    """What an object tracker sees at one control tick."""

    rotation_z: float
    """Rotation about +z since the trial began (rad, unwrapped: two turns read 4 pi)."""
    held: bool
    """The object is still in the hand."""


class ObjectTracker(ABC):
    """Measures the object itself: a camera, an encoder on the object. A target turns one
    into a :class:`TrialMonitor` (:class:`TrackerMonitor`)."""

    @abstractmethod
    def begin(self, trial: int) -> None:
        """Zero the rotation at the start of a trial."""

    @abstractmethod
    def read(self) -> TrackedObject: ...


class TrackerMonitor(TrialMonitor):
    """Revolutions and drops from an :class:`ObjectTracker`: the rotation is the tracker's
    while the object is held, the drop the first tick it is not."""

    def __init__(self, tracker: ObjectTracker) -> None:
        self.tracker = tracker
        self.rotation = 0.0
        self.dropped = False

    def begin(self, trial: int) -> None:
        self.tracker.begin(trial)
        self.rotation, self.dropped = 0.0, False

    def update(self, reading: HandReading) -> bool:
        seen = self.tracker.read()
        if seen.held and math.isfinite(seen.rotation_z):
            self.rotation = float(seen.rotation_z)
        self.dropped = not seen.held
        return self.dropped

    def finish(self, trial: int, steps: int, seconds: float) -> TrialResult:
        whole = math.floor(max(self.rotation, 0.0) / (2 * math.pi))
        return TrialResult(whole, self.rotation, seconds, self.dropped, steps)


class TouchSource(ABC):
    """Fingertip touch on a real hand (the paper's are custom optical sensors)."""

    @abstractmethod
    def read(self) -> np.ndarray:
        """(5,) normal force per fingertip (N); the target applies :data:`TOUCH_THRESHOLD`."""


@dataclass(frozen=True)
class TargetContext:
    """What a target's factory is given besides its own options: the run it evaluates."""

    simulator: str
    """The run's simulator (a stand-in simulates on it)."""
    object: str
    task: str
    hand: HandSpec = HAND


class HardwareTarget(ABC):
    """A hand a policy runs on. Subclasses implement the lifecycle."""

    name: str = "target"

    def __init__(self, hand: HandSpec = HAND) -> None:
        self.hand = hand

    @abstractmethod
    def connect(self) -> None: ...

    @abstractmethod
    def home(self, trial: int) -> HandReading: ...

    @abstractmethod
    def advance(self, setpoint: np.ndarray) -> HandReading:
        """Send the setpoints and return the reading one control period later (a real hand
        keeps the wall-clock period itself; a simulation steps it). A safety check that
        stops the trial raises :class:`SafetyStop`."""

    @abstractmethod
    def stop(self) -> None: ...

    @abstractmethod
    def monitor(self) -> TrialMonitor: ...

    def describe(self) -> dict[str, object]:
        """The target's settings, stored beside its results."""
        return {"name": self.name}

    def trial_timing(self) -> dict[str, float]:
        """Loop timing of the last trial (``late_periods``, ``bus_ms_mean``,
        ``bus_ms_max``); none for a simulation."""
        return {}

    def __enter__(self) -> HardwareTarget:
        try:
            self.connect()
        except BaseException:
            self.stop()  # a half-made connection is stopped safely too
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def hardware_observation(task: Task, reading: HandReading, start: np.ndarray) -> np.ndarray:
    """The policy observation a hand can give: ``[q, setpoint, touch]``, relative to the
    trial's ``start`` setpoints for a start-relative task (as in simulation, where an
    episode's start is its first setpoints)."""
    if task.includes_orientation or task.includes_goal:
        raise UsageError(
            f"task '{task.name}' needs the object orientation in its policy observation, "
            "which a hand does not sense; hardware targets run tasks whose policy sees "
            "joints and touch alone (gait)"
        )
    observation = task.sensed_observation(reading.q, reading.setpoint, reading.touch, start)
    return observation.astype(np.float32)


def next_setpoint(hand: HandSpec, setpoint: np.ndarray, action: np.ndarray) -> np.ndarray:
    """Training's action-to-setpoint map: a step of ``ACTION_SCALE * action``, clipped."""
    action = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    return hand.clip_to_ranges(setpoint + ACTION_SCALE * action)


def run_trial(
    target: HardwareTarget,
    monitor: TrialMonitor,
    policy: Callable[[np.ndarray], np.ndarray],
    task: Task,
    trial: int,
    trial_seconds: float,
) -> TrialResult:
    """One trial: home, then run the policy until the monitor sees a drop or time is up. A
    :class:`SafetyStop` ends it as a stopped trial (no revolutions counted), with the loop
    timing the target measured."""
    dt = target.hand.control_dt
    steps_max = max(1, round(trial_seconds / dt))
    steps, held = 0, 0
    try:
        reading = target.home(trial)
        start = np.array(reading.setpoint, dtype=float)
        monitor.begin(trial)
        while steps < steps_max:
            observation = hardware_observation(task, reading, start)
            action = np.asarray(policy(observation[None]), dtype=float).reshape(-1)
            reading = target.advance(next_setpoint(target.hand, reading.setpoint, action))
            steps += 1
            if monitor.update(reading):
                break
            held += 1
    except SafetyStop as stop:
        result = TrialResult(0, math.nan, max(held, 1) * dt, False, steps, stopped=str(stop))
    else:
        result = monitor.finish(trial, steps, max(held, 1) * dt)
    return replace(result, **target.trial_timing())


def run_trials(
    target: HardwareTarget,
    policy: Callable[[np.ndarray], np.ndarray],
    task: Task,
    trials: int = 10,
    trial_seconds: float = 60.0,
    on_trial: Callable[[TrialResult], None] | None = None,
) -> list[TrialResult]:
    """The revolutions protocol on a target: ``trials`` consecutive trials (paper: ten).
    The target is stopped safely however this ends (error, Ctrl-C); a trial a safety check
    stopped is recorded (``on_trial``) and ends the protocol with its :class:`SafetyStop`."""
    if trials < 1 or not trial_seconds > 0:
        raise UsageError("the revolutions protocol needs trials >= 1 and trial_seconds > 0")
    results = []
    with target:
        monitor = target.monitor()
        for trial in range(trials):
            result = run_trial(target, monitor, policy, task, trial, trial_seconds)
            results.append(result)
            if on_trial is not None:
                on_trial(result)
            if result.stopped:
                raise SafetyStop(result.stopped)
    return results


def revolution_summary(rotation: np.ndarray, seconds: np.ndarray) -> dict[str, float]:
    """The paper's table from per-trial rotation (rad) and time held (s, at least one control
    period): median whole revolutions, mean rotation speed (rad/s: all the trials' rotation
    over all their time held, so a trial counts in proportion to how long it held), mean
    rotation.

    The speed is not the mean of the trials' own speeds (revolutions protocol v2): a trial that
    flicks the object 0.95 rad in 0.3 s and drops counted 3.2 rad/s there, and four such flicks
    took a policy that turned 0.033 rad/s while it held to a mean of 0.851 rad/s."""
    rotation = np.asarray(rotation, dtype=float)
    seconds = np.asarray(seconds, dtype=float)
    whole = np.floor(np.maximum(rotation, 0.0) / (2 * math.pi))
    return {
        "median_revolutions": float(np.median(whole)),
        "mean_speed": float(rotation.sum() / seconds.sum()),
        "mean_rotation_z": float(np.mean(rotation)),
    }


def summarise_trials(results: list[TrialResult]) -> dict[str, float]:
    """:func:`revolution_summary` of trial results (revolutions stand in for unknown angles)."""
    rotation = np.array([r.counted_rotation for r in results])
    summary = revolution_summary(rotation, np.array([r.seconds for r in results]))
    summary["median_revolutions"] = float(np.median([r.revolutions for r in results]))
    summary["drops"] = float(sum(r.dropped for r in results))
    return summary


TARGET_PROTOCOLS = ("revolutions",)
"""Protocols a hardware target can run (the others need states only a simulator restores)."""
TARGETS_DIR = "targets"


def target_result_path(run_dir: Path, target: str, protocol: str = "revolutions") -> Path:
    return run_dir / TARGETS_DIR / f"{target}-{protocol}.json"


def load_target_results(run_dir: Path) -> dict[str, dict[str, Any]]:
    """Complete target evaluations stored beside a run, by target name."""
    results = {}
    for path in sorted((run_dir / TARGETS_DIR).glob("*-revolutions.json")):
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if data.get("complete"):
            results[data["target"]["name"]] = data
    return results

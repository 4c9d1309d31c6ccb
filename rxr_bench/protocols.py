"""Evaluation protocols: how a trained policy is scored, the same way for every method.

A protocol (a plugin, see ``plugins/protocols/``) says which episodes it needs, as an
:class:`EpisodePlan` over the evaluation set (:mod:`rxr_bench.evaluation.evalset`), and turns the
recorded :class:`EpisodeRecords` into named metrics. The harness runs each distinct plan once
with the deterministic policy (the squashed mean action) at full gravity, so evaluation is a
function of the checkpoint and the evaluation set alone.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from rxr_bench.envs import EpisodeBatch
from rxr_bench.errors import RxrBenchError
from rxr_bench.evaluation.evalset import EvalSet
from rxr_bench.plugins import get_registry
from rxr_bench.progress import Progress
from rxr_bench.recording import Recorder
from rxr_bench.simulator import STANDARD_GRAVITY, Simulator
from rxr_bench.task import HELD_TIPS, Task

if TYPE_CHECKING:
    from rxr_bench.budgets import Budget


@dataclass(frozen=True)
class EpisodePlan:
    """Episodes a protocol needs: the first ``starts`` states of the evaluation set (all when
    None), each run for ``horizon`` control steps (the task's episode length when None) or
    until it terminates. With ``from_grasp``, episode ``i`` starts instead from the start
    grasp placed with trial ``i``'s seeded error (:meth:`Simulator.placed_grasp`), as trials
    on the real hand do."""

    starts: int | None = None
    horizon: int | None = None
    from_grasp: bool = False

    def steps(self, task: Task) -> int:
        """The control steps each episode runs at most."""
        return self.horizon if self.horizon is not None else task.episode_steps


def plan_starts(
    plan: EpisodePlan, task: Task, sim: Simulator, eval_set: EvalSet
) -> tuple[np.ndarray, np.ndarray]:
    """The start states and goals of ``plan``'s episodes."""
    if plan.from_grasp:
        count = plan.starts if plan.starts is not None else len(eval_set)
        states = np.stack([sim.placed_grasp(i) for i in range(count)])
        root_quat = sim.object_pose(sim.initial_state())[1]
        return states, task.goal_for(root_quat, np.random.default_rng(0), count)
    count = len(eval_set) if plan.starts is None else min(plan.starts, len(eval_set))
    return eval_set.states[:count], eval_set.goals[:count]


@dataclass
class EpisodeRecords:
    """Per-episode outcomes, one entry per start state, in evaluation-set order."""

    returns: np.ndarray
    success: np.ndarray
    """Whether the episode reached the task's success condition at some step."""
    dropped: np.ndarray
    rotation_z: np.ndarray
    """Accumulated rotation about z at the last step before a drop (or at the end)."""
    held_rotation_z: np.ndarray
    """The same, counting only steps that end with the object held (at least
    ``HELD_TIPS`` fingertips touching): what a person counting revolutions counts, never
    the spin of an object flung out of the fingers before it has fallen."""
    held_steps: np.ndarray
    """Control steps before the drop (the whole episode when none)."""
    length: np.ndarray
    control_dt: float

    def __len__(self) -> int:
        return len(self.returns)


class Protocol(ABC):
    """One evaluation protocol. ``metrics`` lists what :meth:`score` returns, the first being
    the protocol's headline; ``leaderboard`` the metrics that get a leaderboard table (higher
    is better unless listed in ``lower_is_better``)."""

    name: ClassVar[str]
    version: ClassVar[str] = "1"
    metrics: ClassVar[tuple[str, ...]]
    leaderboard: ClassVar[tuple[str, ...]]
    lower_is_better: ClassVar[tuple[str, ...]] = ()
    """Metrics where less is better (regression checks mirror their test)."""

    rescores: ClassVar[tuple[str, ...]] = ()
    """Older versions of this protocol that ran the same episodes and stored the outcomes
    this version scores: their stored results can be brought to this version without
    running anything (:meth:`score_stored`, ``rxr-bench rescore``,
    :mod:`rxr_bench.results.rescore`)."""

    @abstractmethod
    def plan(self, task: Task, control_dt: float) -> EpisodePlan: ...

    @abstractmethod
    def score(self, records: EpisodeRecords) -> dict[str, float]: ...

    def score_stored(self, per_episode: dict[str, list], control_dt: float) -> dict[str, float]:
        """This version's metrics from an older version's stored ``per_episode`` outcomes
        (one of :attr:`rescores`); only protocols that declare ``rescores`` implement it."""
        raise NotImplementedError(f"protocol {self.name!r} cannot rescore stored results")


def load_protocols(task: str | None = None, budget: Budget | None = None) -> list[Protocol]:
    """Every registered protocol that applies to ``task`` (every one when None), built with
    its defaults, and the options the budget sizes (``trial_seconds``) where the protocol
    declares them."""
    sized = {} if budget is None else {"trial_seconds": float(budget.trial_seconds)}
    protocols = []
    for entry in get_registry().entries("protocol"):
        spec = entry.spec
        if task is not None and spec.tasks and task not in spec.tasks:
            continue
        if not spec.built:
            continue
        defaults = spec.defaults()
        options = {**defaults, **{k: v for k, v in sized.items() if k in defaults}}
        protocol = spec.load_factory()(**options)
        if not isinstance(protocol, Protocol):
            raise RxrBenchError(
                f"protocol '{spec.name}' factory returned {type(protocol).__name__}"
            )
        protocols.append(protocol)
    return protocols


def run_episodes(
    policy,
    task: Task,
    sim: Simulator,
    eval_set: EvalSet,
    plan: EpisodePlan,
    recorder: Recorder | None = None,
    label: str = "",
    bar: Progress | None = None,
) -> EpisodeRecords:
    """Run the deterministic ``policy`` (observations -> actions in [-1, 1], numpy) from the
    planned evaluation states; returns :class:`EpisodeRecords`. With a ``recorder``, every
    episode is recorded to MCAP under ``label``."""
    sim.set_gravity(STANDARD_GRAVITY)  # full gravity, whatever a curriculum left it at
    starts, goals = plan_starts(plan, task, sim, eval_set)
    count = len(starts)
    horizon = plan.steps(task)
    batch = EpisodeBatch(task, sim, count, "down", None)
    batch.reset(np.arange(count), np.random.default_rng(0), states=starts, goals=goals)
    if recorder is not None:
        recorder.begin(label, starts, goals, batch.readout)
    returns = np.zeros(count)
    done = np.zeros(count, dtype=bool)
    success = np.zeros(count, dtype=bool)
    dropped = np.zeros(count, dtype=bool)
    rotation = np.zeros(count)
    held_rotation = np.zeros(count)
    held = np.zeros(count, dtype=int)
    length = np.zeros(count, dtype=int)
    for _ in range(horizon):
        actions = np.clip(np.asarray(policy(batch.observe()), dtype=float), -1.0, 1.0)
        reward, info = batch.step(actions)
        active = ~done
        returns[active] += reward[active]
        length[active] += 1
        success[active] |= info["success"][active]
        drop_now = active & info["dropped"]
        dropped |= drop_now
        keep = active & ~info["dropped"]
        in_hand = keep & (info["tips_in_contact"] >= HELD_TIPS)
        held_rotation[in_hand] += info["rotation_z"][in_hand] - rotation[in_hand]
        rotation[keep] = info["rotation_z"][keep]
        held[keep] += 1
        done |= info["terminated"]
        if recorder is not None:
            recorder.step(batch.readout, actions, active, active & info["terminated"])
        if bar is not None:
            bar.update(1)
        if done.all():
            break
    records = EpisodeRecords(
        returns=returns,
        success=success,
        dropped=dropped,
        rotation_z=rotation,
        held_rotation_z=held_rotation,
        held_steps=held,
        length=length,
        control_dt=sim.hand.control_dt,
    )
    if recorder is not None:
        outcomes = [
            {
                "return": float(returns[i]),
                "dropped": bool(dropped[i]),
                "success": bool(success[i]),
                "rotation_z": float(rotation[i]),
                "held_steps": int(held[i]),
            }
            for i in range(count)
        ]
        recorder.end(outcomes, sim.hand.control_dt)
    return records


def evaluate_protocols(
    policy,
    task: Task,
    sim: Simulator,
    eval_set: EvalSet,
    protocols: list[Protocol],
    recorder: Recorder | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Every protocol's metrics; episodes shared between protocols with the same plan (and
    recorded once, labelled with the protocols that use them)."""
    plans = {p.name: p.plan(task, sim.hand.control_dt) for p in protocols}
    users: dict[EpisodePlan, list[str]] = {}
    for name, plan in plans.items():
        users.setdefault(plan, []).append(name)
    bar = Progress(sum(p.steps(task) for p in users), "evaluate", "step", enabled=progress)
    cache: dict[EpisodePlan, EpisodeRecords] = {}
    results: dict[str, Any] = {}
    for protocol in protocols:
        plan = plans[protocol.name]
        if plan not in cache:
            label = "+".join(users[plan])
            before = bar.n
            cache[plan] = run_episodes(policy, task, sim, eval_set, plan, recorder, label, bar)
            bar.update_to(before + plan.steps(task))  # episodes that all ended early
        records = cache[plan]
        metrics = protocol.score(records)
        missing = [m for m in protocol.metrics if m not in metrics]
        if missing:
            raise ValueError(f"protocol {protocol.name!r} did not report {missing}")
        results[protocol.name] = {
            "version": protocol.version,
            "episodes": len(records),
            "horizon": plan.steps(task),
            "from_grasp": plan.from_grasp,
            "metrics": {k: float(v) for k, v in metrics.items()},
            "leaderboard": list(protocol.leaderboard),
            "lower_is_better": list(protocol.lower_is_better),
            "per_episode": {
                "returns": records.returns.tolist(),
                "rotation_z": records.rotation_z.tolist(),
                "held_rotation_z": records.held_rotation_z.tolist(),
                "held_steps": records.held_steps.tolist(),
                "success": records.success.astype(int).tolist(),
            },
        }
    bar.close()
    return results

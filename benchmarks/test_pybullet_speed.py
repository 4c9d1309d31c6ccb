"""The PyBullet backend's batched step against bare PyBullet physics on the same world.

The backend steps each copy in turn on one PyBullet world: it restores the copy's exact
state, runs the explicit PD loop for a control period and captures the state (contacts
included). The baseline runs the same number of ``stepSimulation`` calls with the same PD
loop on the same world, with no restore and no capture: the physics floor. The ratio shows
what exactness costs on this engine.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.conftest import short, verdict
from rxr_bench.build import build_simulator
from rxr_bench.plugins import get_registry

BATCH = 4
FLOOR = 0.5


def _bare(world, steps: int, setpoint: np.ndarray) -> None:
    p, cid, hand = world.p, world.client, world.config.hand
    n = len(world.joints)
    for _ in range(steps):
        joint_states = p.getJointStates(world.hand_id, world.joints, physicsClientId=cid)
        q = np.fromiter((s[0] for s in joint_states), float, n)
        qd = np.fromiter((s[1] for s in joint_states), float, n)
        tau = np.clip(hand.kp * (setpoint - q) - hand.kd * qd, -world.limit, world.limit)
        p.setJointMotorControlArray(world.hand_id, world.joints, p.TORQUE_CONTROL, forces=tau,
                                    physicsClientId=cid)  # fmt: skip
        p.stepSimulation(physicsClientId=cid)


def test_pybullet_batched_step_against_bare_physics(benchmark) -> None:
    sim = build_simulator(get_registry(), "pybullet", "cube")
    try:
        states = np.repeat(sim.initial_state()[None], BATCH, axis=0)
        setpoint = sim.readout(states).setpoint[0]
        targets = np.repeat(setpoint[None, None], BATCH, axis=0)
        steps = BATCH * sim.hand.substeps
        best_ours = best_bare = float("inf")
        for _ in range(2 if short() else 5):
            started = time.perf_counter()
            sim.step(states, targets)
            best_ours = min(best_ours, time.perf_counter() - started)
            sim.world.set_state(states[0])
            started = time.perf_counter()
            _bare(sim.world, steps, setpoint)
            best_bare = min(best_bare, time.perf_counter() - started)
        ratio = best_bare / best_ours
        benchmark.extra_info.update(ours_steps_per_s=steps / best_ours,
                                    bare_steps_per_s=steps / best_bare, ratio=ratio)  # fmt: skip
        print(
            f"\npybullet step: {steps / best_ours:,.0f} physics steps/s, bare physics "
            f"{steps / best_bare:,.0f}/s: {verdict('against bare physics', ratio, FLOOR)}"
        )
        benchmark.pedantic(sim.step, args=(states, targets), rounds=1, iterations=1)
        assert ratio >= FLOOR
    finally:
        sim.close()

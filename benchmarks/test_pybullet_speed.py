"""The PyBullet backend's batched step against bare PyBullet physics on the same world.

The backend steps each copy in turn on one PyBullet world: it restores the copy's exact
state, runs the explicit PD loop for a control period and captures the state (contacts
included). The baseline runs the same number of ``stepSimulation`` calls with the same PD
loop on the same world, with no restore and no capture: the physics floor. The ratio shows
what exactness costs on this engine.
"""

from __future__ import annotations

import numpy as np

from benchmarks.conftest import Ratio, interleaved_times, short, verdict
from rxr_bench.build import build_simulator
from rxr_bench.plugins import get_registry

BATCH = 4
FLOOR = 0.69
"""Short mode (CI), three runs: best 0.93-0.95 (rounds 0.91-0.95); 0.75 of the lowest best."""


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


def measure(rounds: int, benchmark=None) -> tuple[Ratio, dict[str, float]]:
    sim = build_simulator(get_registry(), "pybullet", "cube")
    try:
        states = np.repeat(sim.initial_state()[None], BATCH, axis=0)
        setpoint = sim.readout(states).setpoint[0]
        targets = np.repeat(setpoint[None, None], BATCH, axis=0)
        steps = BATCH * sim.hand.substeps

        def bare() -> None:
            sim.world.set_state(states[0])
            _bare(sim.world, steps, setpoint)

        ours, theirs = interleaved_times([lambda: sim.step(states, targets), bare], rounds)
        if benchmark is not None:
            benchmark.pedantic(sim.step, args=(states, targets), rounds=1, iterations=1)
        return Ratio.of(ours, theirs), {"ours_steps_per_s": steps / min(ours),
                                        "bare_steps_per_s": steps / min(theirs)}  # fmt: skip
    finally:
        sim.close()


def test_pybullet_batched_step_against_bare_physics(benchmark) -> None:
    ratio, figures = measure(2 if short() else 5, benchmark)
    benchmark.extra_info.update(ratio=ratio.best, **figures)
    print(
        f"\npybullet step: {figures['ours_steps_per_s']:,.0f} physics steps/s, bare physics "
        f"{figures['bare_steps_per_s']:,.0f}/s: {verdict('against bare physics', ratio, FLOOR)}"
    )
    assert ratio.best >= FLOOR

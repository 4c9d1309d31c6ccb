"""Model checks for one simulator backend and object (``rxr-bench check-sim``).

Each check uses only the :class:`~rxr_bench.simulator.Simulator` interface and compares the
engine against the engine-independent definitions (analytic kinematics of the hand spec,
mass and inertia of the geometry), so agreement of every backend with the definitions is
agreement of the backends with each other.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rxr_bench.hand import fingertip_positions
from rxr_bench.simulator import Simulator

FK_TOLERANCE = 1e-6
"""Fingertip positions must match the analytic kinematics to this (m)."""
INERTIA_TOLERANCE = 1e-6
"""Object mass and inertia must match the geometry to this, relative."""


def random_joint_configs(sim: Simulator, count: int, seed: int) -> np.ndarray:
    ranges = sim.hand.joint_ranges
    rng = np.random.default_rng(seed)
    return rng.uniform(ranges[:, 0], ranges[:, 1], size=(count, sim.hand.n_joints))


def kinematics_error(sim: Simulator, count: int = 100, seed: int = 0) -> float:
    """Largest fingertip distance (m) between the engine and the analytic kinematics."""
    worst = 0.0
    for q in random_joint_configs(sim, count, seed):
        diff = sim.fingertips(q) - fingertip_positions(q, sim.hand)
        worst = max(worst, float(np.linalg.norm(diff, axis=1).max()))
    return worst


def inertia_errors(sim: Simulator) -> tuple[float, float]:
    """Relative error of the engine's object mass and inertia tensor against the geometry."""
    mass, inertia = sim.object_inertia()
    want_mass, want_inertia = sim.geometry.mass, sim.geometry.inertia()
    mass_error = abs(mass - want_mass) / want_mass
    inertia_error = float(np.abs(inertia - want_inertia).max() / np.abs(want_inertia).max())
    return mass_error, inertia_error


def hold_grasp(sim: Simulator, seconds: float = 2.0) -> dict[str, Any]:
    """Hold the initial grasp's setpoints for ``seconds``; report heights and contacts."""
    start = sim.initial_state()
    first = sim.readout(start)
    periods = round(seconds / sim.hand.control_dt)
    targets = np.repeat(first.setpoint[:, None], periods, axis=1)
    result = sim.step(start[None], targets, record_substeps=True)
    assert result.substep_object_z is not None
    end = sim.readout(result.states[0, -1:])
    min_height = float(np.min(result.substep_object_z))
    return {
        "seconds": seconds,
        "initial_object_pos": first.object_pos[0].tolist(),
        "initial_q": first.q[0].round(6).tolist(),
        "min_height": min_height,
        "drop_height": sim.grasp.drop_height,
        "held": bool(not result.diverged[0] and min_height > sim.grasp.drop_height),
        "tips_in_contact_start": int(first.tip_contact[0].sum()),
        "tips_in_contact_end": int(end.tip_contact[0].sum()),
        "non_tip_contacts_start": int(first.non_tip_contact[0]),
    }


def noisy_actions(sim: Simulator, batch: int, periods: int, sigma: float, seed: int) -> np.ndarray:
    base = sim.readout(sim.initial_state()).setpoint
    rng = np.random.default_rng(seed)
    return base[:, None] + rng.normal(0.0, sigma, size=(batch, periods, sim.hand.n_joints))


def _first_diverged(states: np.ndarray) -> dict[int, int]:
    """{copy: first period whose state is not finite} over (B, T, S) states."""
    bad = ~np.all(np.isfinite(states), axis=-1)
    return {int(i): int(bad[i].argmax()) for i in np.flatnonzero(bad.any(axis=1))}


def determinism(sim: Simulator, batch: int = 4, periods: int = 4, seed: int = 0) -> dict[str, Any]:
    """Same inputs twice must give identical states; restoring mid-way must not change them.

    A copy that diverges (its state goes non-finite) under this noisy control is reported as
    divergence, with the copy and period, not as non-determinism: the comparisons cover the
    copies that stayed finite in every run, and ``diverged`` lists the others. Divergence
    here means the object's model is unstable under modest noise (the built-in objects never
    do; a third-party object's model can)."""
    states = np.repeat(sim.initial_state()[None], batch, axis=0)
    actions = noisy_actions(sim, batch, periods, 0.15, seed)
    first = sim.step(states, actions).states
    second = sim.step(states, actions).states
    half = periods // 2
    middle = first[:, half - 1]
    finite_middle = np.all(np.isfinite(middle), axis=-1)
    resumed = np.full_like(first[:, half:], np.nan)
    if finite_middle.any():
        resumed[finite_middle] = sim.step(
            middle[finite_middle], actions[finite_middle, half:]
        ).states
    diverged: dict[int, int] = {}
    for run, offset in ((first, 0), (second, 0), (resumed, half)):
        for copy, period in _first_diverged(run).items():
            diverged[copy] = min(diverged.get(copy, periods), period + offset)
    ok = np.array([i not in diverged for i in range(batch)])
    dt = sim.hand.control_dt
    return {
        "repeat_identical": bool(np.array_equal(first[ok], second[ok])),
        "restore_identical": bool(np.array_equal(resumed[ok], first[ok, half:])),
        "restore_max_abs_diff": float(np.max(np.abs(resumed[ok] - first[ok, half:]), initial=0.0)),
        "compared_copies": int(ok.sum()),
        "diverged": [
            {"copy": c, "period": p, "time_s": round((p + 1) * dt, 3)}
            for c, p in sorted(diverged.items())
        ],
    }


def noisy_control(
    sim: Simulator, seconds: float = 1.0, sigma: float = 0.1, batch: int = 4, seed: int = 1
) -> dict[str, Any]:
    """``seconds`` of noisy setpoints around the grasp: no divergence, no engine warnings."""
    before = sim.warning_counts()
    periods = round(seconds / sim.hand.control_dt)
    states = np.repeat(sim.initial_state()[None], batch, axis=0)
    result = sim.step(states, noisy_actions(sim, batch, periods, sigma, seed))
    after = sim.warning_counts()
    new = {k: v - before.get(k, 0) for k, v in after.items() if v - before.get(k, 0)}
    return {"diverged": int(result.diverged.sum()), "warnings": new}


def physics_speed(sim: Simulator, batch: int = 8, periods: int = 5) -> float:
    """Physics steps per second of the batched step on noisy control."""
    states = np.repeat(sim.initial_state()[None], batch, axis=0)
    actions = noisy_actions(sim, batch, periods, 0.1, 2)
    started = time.perf_counter()
    sim.step(states, actions)
    elapsed = time.perf_counter() - started
    return batch * periods * sim.hand.substeps / elapsed


@dataclass
class SimCheckReport:
    simulator: str
    object: str
    figures: dict[str, Any] = field(default_factory=dict)
    passed: dict[str, bool] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(self.passed.values())

    def as_dict(self) -> dict[str, Any]:
        return {
            "simulator": self.simulator,
            "object": self.object,
            "ok": self.ok,
            "passed": self.passed,
            "figures": self.figures,
        }


def run_sim_checks(sim: Simulator) -> SimCheckReport:
    report = SimCheckReport(simulator=sim.name, object=sim.geometry.name)
    fk = kinematics_error(sim)
    mass_error, inertia_error = inertia_errors(sim)
    grasp = hold_grasp(sim)
    repeat = determinism(sim)
    noise = noisy_control(sim)
    report.figures = {
        "fingertip_max_error_m": fk,
        "mass_rel_error": mass_error,
        "inertia_rel_error": inertia_error,
        "grasp": grasp,
        "determinism": repeat,
        "noisy_control": noise,
        "physics_steps_per_s": physics_speed(sim),
    }
    report.passed = {
        "kinematics": fk <= FK_TOLERANCE,
        "mass_and_inertia": max(mass_error, inertia_error) <= INERTIA_TOLERANCE,
        "grasp_holds": grasp["held"],
        "deterministic": repeat["repeat_identical"] and repeat["restore_identical"],
        "no_divergence": not repeat["diverged"],
        "noisy_control": noise["diverged"] == 0 and not noise["warnings"],
    }
    return report

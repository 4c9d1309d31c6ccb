"""The MuJoCo Warp backend on Warp's CPU device, against the MuJoCo CPU engine.

MuJoCo Warp computes in float32, so agreement with the CPU engine (float64) is to stated
bounds, never bit for bit; repeat and restore on one device are bit for bit. Without the
``gpu`` extra these tests skip, except under CI, where a missing extra is a failure.
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest

from rxr_bench.build import build_simulator
from rxr_bench.checks import run_sim_checks
from rxr_bench.errors import UsageError
from rxr_bench.plugins import get_registry
from rxr_bench.simulator import PhysicsParams

if importlib.util.find_spec("mujoco_warp") is None:
    if os.environ.get("CI"):
        raise RuntimeError("CI needs the gpu extra for these tests: pip install -e '.[dev,gpu]'")
    pytest.skip("the gpu extra is not installed", allow_module_level=True)

QPOS_BOUND = 2e-4
"""Joint angles (rad) and object pose (m, quaternion) after 0.6-1 s of noisy control with
pushes from the grasp; measured 1e-5-5e-5."""
QVEL_BOUND = 2e-2
"""Joint and object velocities (rad/s, m/s) at the same point; measured ~5e-4 (contact
forces in float32 kick velocities more than positions)."""
FORCE_BOUND = 5e-3
"""Fingertip contact forces (N) of the same states, read by each engine; measured 5e-4."""


@pytest.fixture(scope="module")
def engines():
    registry = get_registry()
    cpu = build_simulator(registry, "mujoco", "cube", options={"nthread": 1})
    warp = build_simulator(registry, "mujoco_warp", "cube", options={"device": "cpu"})
    yield cpu, warp
    cpu.close()
    warp.close()


def noisy_walk(sim, batch: int, periods: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Start states at the CPU engine's grasp and a setpoint random walk about it."""
    states = np.repeat(sim.initial_state()[None], batch, axis=0)
    steps = np.random.default_rng(seed).normal(0, 0.02, (batch, periods, 15))
    setpoints = states[:, None, sim._target] + np.cumsum(steps, axis=1)
    return states, sim.hand.clip_to_ranges(setpoints)


def split(sim, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return states[..., sim._qpos], states[..., sim._qvel]


def test_registered_like_any_plugin_and_listed(cli_inline) -> None:
    entry = get_registry().entry("simulator", "mujoco_warp")
    assert entry.origin.entry_point == "simulators"
    listing = cli_inline("plugins", "--kind", "simulator")
    assert listing.returncode == 0
    line = next(row for row in listing.stdout.splitlines() if "mujoco_warp" in row)
    assert "needs: pip install" not in line  # the extra is installed here


def test_a_missing_extra_is_a_one_line_usage_error(monkeypatch, cli_inline) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "warp" else real(name, *a)
    )
    with pytest.raises(
        UsageError, match=r"needs warp, not installed: pip install 'rxr-bench\[gpu\]'"
    ):
        build_simulator(get_registry(), "mujoco_warp", "cube")
    listing = cli_inline("plugins", "--kind", "simulator")
    assert "[needs: pip install 'rxr-bench[gpu]']" in listing.stdout
    checked = cli_inline("check-sim", "--simulator", "mujoco_warp", "--object", "cube")
    assert checked.returncode == 2
    assert checked.stderr.strip().count("\n") == 0 and "pip install" in checked.stderr


def test_an_unknown_device_names_the_valid_ones() -> None:
    with pytest.raises(UsageError, match=r"device 'tpu'.*valid: auto, cpu"):
        build_simulator(get_registry(), "mujoco_warp", "cube", options={"device": "tpu"})


def test_trajectories_and_readouts_agree_with_the_cpu_engine(engines) -> None:
    cpu, warp = engines
    states, setpoints = noisy_walk(cpu, batch=6, periods=6, seed=0)
    pushes = np.random.default_rng(1).normal(0, 0.3, (6, 6, 3))
    ours = warp.step(states, setpoints, record_substeps=True, forces=pushes)
    theirs = cpu.step(states, setpoints, record_substeps=True, forces=pushes)
    assert not ours.diverged.any() and not theirs.diverged.any()
    (q_warp, v_warp), (q_cpu, v_cpu) = split(warp, ours.states), split(cpu, theirs.states)
    assert np.abs(q_warp - q_cpu).max() < QPOS_BOUND
    assert np.abs(v_warp - v_cpu).max() < QVEL_BOUND
    assert np.abs(ours.substep_object_z - theirs.substep_object_z).max() < QPOS_BOUND
    assert np.abs(ours.states[..., 0] - theirs.states[..., 0]).max() < 1e-9  # the host clock
    # the controllers' state is computed on the host, identically
    assert np.array_equal(ours.states[..., cpu._setpoint], theirs.states[..., cpu._setpoint])
    read_warp, read_cpu = warp.readout(ours.states[:, -1]), cpu.readout(ours.states[:, -1])
    assert np.array_equal(read_warp.tip_contact, read_cpu.tip_contact)
    assert np.array_equal(read_warp.non_tip_contact, read_cpu.non_tip_contact)
    assert np.abs(read_warp.tip_force - read_cpu.tip_force).max() < FORCE_BOUND
    # the pushes act: without them the trajectory is another one
    unpushed = warp.step(states[:2], setpoints[:2])
    assert np.abs(unpushed.states[:, -1] - ours.states[:2, -1]).max() > 10 * QPOS_BOUND


def test_the_grasp_settles_as_on_the_cpu_engine(engines) -> None:
    """Closed and settled on the device, the grasp is the CPU engine's (that it then holds
    for 2 s is the model checks' ``grasp_holds``, below)."""
    cpu, warp = engines
    assert np.abs(warp.initial_state() - cpu.initial_state()).max() < QPOS_BOUND


def test_the_model_checks_pass_and_repeat_and_restore_are_bit_for_bit(engines) -> None:
    _, warp = engines
    report = run_sim_checks(warp)
    assert report.ok, report.passed
    assert report.figures["determinism"]["restore_max_abs_diff"] == 0.0


def test_gravity_and_model_limits_reach_the_device(engines) -> None:
    """Changed at run time on both engines, the two still agree; and each change moves the
    trajectory, so a change that stayed on the host would fail the agreement."""
    cpu, warp = engines
    states, setpoints = noisy_walk(cpu, batch=2, periods=4, seed=2)
    nominal = warp.step(states, setpoints).states
    for change, undo in (
        (lambda s: s.set_gravity(0.0), lambda s: s.set_gravity(-9.81)),
        (lambda s: s.set_model_limits(0.05, 0.5), lambda s: s.set_model_limits(None, 1.0)),
    ):
        for sim in engines:
            change(sim)
        try:
            ours, theirs = warp.step(states, setpoints).states, cpu.step(states, setpoints).states
        finally:
            for sim in engines:
                undo(sim)
        assert np.abs(split(warp, ours)[0] - split(cpu, theirs)[0]).max() < QPOS_BOUND
        assert np.abs(split(warp, ours)[0] - split(warp, nominal)[0]).max() > 10 * QPOS_BOUND
    assert np.array_equal(warp.step(states, setpoints).states, nominal)


def test_joint_offsets_and_servo_limits_act_as_on_the_cpu_engine() -> None:
    registry = get_registry()
    offsets = tuple(0.05 if j % 3 == 1 else 0.0 for j in range(15))
    params = PhysicsParams(joint_offsets=offsets, velocity_limit=0.6, latency=0.05)
    cpu = build_simulator(registry, "mujoco", "cube", params=params, options={"nthread": 1})
    warp = build_simulator(registry, "mujoco_warp", "cube", params=params)
    states, setpoints = noisy_walk(cpu, batch=2, periods=3, seed=3)
    ours, theirs = warp.step(states, setpoints).states, cpu.step(states, setpoints).states
    assert np.abs(split(warp, ours)[0] - split(cpu, theirs)[0]).max() < QPOS_BOUND


def test_an_overflowing_world_is_reported_diverged_and_counted() -> None:
    """One contact allocated per world: the grasp's contacts cannot all be kept, so the
    worlds' physics would be wrong; they come back NaN and diverged, and the overflow is
    counted by kind."""
    tight = build_simulator(
        get_registry(), "mujoco_warp", "cube", options={"device": "cpu", "nconmax": 1}
    )
    cpu = build_simulator(get_registry(), "mujoco", "cube", options={"nthread": 1})
    states, setpoints = noisy_walk(cpu, batch=2, periods=1, seed=4)
    result = tight.step(states, setpoints)
    assert result.diverged.tolist() == [True, True]
    assert np.isnan(result.states).all()
    counted = {k: v for k, v in tight.warning_counts().items() if k.startswith("overflow_")}
    assert counted and min(counted.values()) >= 2, counted

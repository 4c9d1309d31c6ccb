"""The MuJoCo Warp backend on Warp's CPU device, against the MuJoCo CPU engine.

MuJoCo Warp computes in float32, so agreement with the CPU engine (float64) is to stated
bounds, never bit for bit; repeat and restore on one device are bit for bit. Without the
``gpu`` extra these tests skip, except under CI, where a missing extra is a failure.
"""

from __future__ import annotations

import importlib.util
import json
import os

import numpy as np
import pytest
import torch

from rxr_bench.budgets import get_budget
from rxr_bench.build import build_simulator
from rxr_bench.checks import run_sim_checks
from rxr_bench.control import setpoint_profile
from rxr_bench.envs import EpisodeBatch, load_task
from rxr_bench.envs.resident import ResidentEpisodeBatch, ResidentTorchEnv, offers_resident_worlds
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.errors import UsageError
from rxr_bench.plugins import get_registry
from rxr_bench.resolve import RunRequest, resolve_run
from rxr_bench.runner import Run
from rxr_bench.simulator import PhysicsParams
from rxr_bench.training.ppo import ActorCritic, PPOTrainer
from rxr_bench.training.ppo_config import PPOConfig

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


# -- the resident environment: the worlds stay on the device between control periods ------


def test_a_periods_setpoint_profile_on_the_device_is_the_host_profile() -> None:
    """The servo limits' profile (velocity limit and latency), computed in torch for one
    period, is :func:`setpoint_profile`'s to the bit."""
    from rxr_bench_plugins.simulators.mujoco_warp_resident import period_profile

    rng = np.random.default_rng(5)
    setpoint, target, new = (rng.normal(0, 0.5, (4, 15)) for _ in range(3))
    for limit, latency in ((float("inf"), 0), (0.6, 0), (0.6, 25), (3.0, 50)):
        host = setpoint_profile(setpoint, target, new[:, None], 50, 0.002, limit, latency)
        device = period_profile(*map(torch.from_numpy, (setpoint, target, new)), 50, 0.002,
                                limit, latency)  # fmt: skip
        assert np.array_equal(device.numpy(), host[:, 0]), (limit, latency)


@pytest.mark.parametrize("options", [{}, {"setpoints": True}], ids=["gait", "setpoints"])
def test_the_resident_environment_steps_as_the_host_path(engines, options) -> None:
    """From the same states with the same actions, with drops and a partial reset on the
    way, the resident batch's rewards, observations, terminations and states are the host
    batch's (on one device the physics is the same program, and the readout's forward pass
    starts from a zeroed warm start as the host's does: without that, the fingertip forces
    in the critic's observation differ by ~5e-4 N); the same with the absolute setpoints
    observed."""
    cpu, warp = engines
    task = load_task("gait", options)
    walked, _ = noisy_walk(cpu, batch=4, periods=1, seed=6)
    starts = warp.step(walked, warp.hand.clip_to_ranges(walked[:, None, warp._target] + 0.05))
    starts = starts.states[:, 0]
    host, resident = EpisodeBatch(task, warp, 4), ResidentEpisodeBatch(task, warp, 4)
    for batch in (host, resident):
        batch.reset(np.arange(4), np.random.default_rng(0), starts)
    rng = np.random.default_rng(7)
    dropped = 0
    for step in range(6):
        if step == 3:  # copies 1 and 3 start new episodes from other states
            for batch in (host, resident):
                batch.reset(np.array([1, 3]), np.random.default_rng(0), starts[[0, 2]])
        actions = rng.normal(0, 0.6, (4, 15)).clip(-1, 1)
        actions[0] = -1.0  # copy 0 opens its hand: drops
        reward, info = host.step(actions)
        device_reward, device_info = resident.step(torch.from_numpy(actions))
        np.testing.assert_allclose(device_reward.numpy(), reward, rtol=0, atol=1e-9)
        for key in ("dropped", "terminated", "truncated"):
            assert np.array_equal(device_info[key].numpy(), info[key]), key
        np.testing.assert_allclose(device_info["rotation_z"].numpy(), info["rotation_z"],
                                   atol=1e-9)  # fmt: skip
        np.testing.assert_allclose(resident.observe().numpy(), host.observe(), atol=1e-6)
        np.testing.assert_allclose(resident.critic_observe().numpy(), host.critic_observe(),
                                   atol=1e-6)  # fmt: skip
        np.testing.assert_allclose(resident.states, host.states, atol=1e-9)
        dropped += int(info["dropped"].sum())
        done = np.flatnonzero(info["terminated"])
        for batch in (host, resident):
            batch.reset(done, np.random.default_rng(step), starts[done])
    assert dropped > 0  # the drop rule and the drop reward were compared too


def test_a_run_on_mujoco_warp_trains_resident_and_only_device_scored_tasks_do(
    engines, tmp_path
) -> None:
    cpu, warp = engines
    gait, g2r = load_task("gait"), load_task("g2r")
    request = RunRequest(method="fi", task="gait", object="cube", simulator="mujoco_warp")
    budget = get_budget("smoke")
    run = Run.create(resolve_run(get_registry(), request), budget, tmp_path / "run",
                     progress=False, log=False)  # fmt: skip
    batch, env = run._training_env(gait, warp, budget, None, 0)
    assert isinstance(batch, ResidentEpisodeBatch) and isinstance(env, ResidentTorchEnv)
    recorded = json.loads((tmp_path / "run" / "environment.json").read_text())
    assert recorded == {"kind": "resident", "device": "cpu", "copies": budget.num_envs}
    assert offers_resident_worlds(warp, gait)
    assert not offers_resident_worlds(cpu, gait) and not offers_resident_worlds(warp, g2r)
    with pytest.raises(UsageError, match="task g2r cannot be scored on a device"):
        ResidentEpisodeBatch(g2r, warp, 2)
    with pytest.raises(UsageError, match="simulator mujoco keeps no worlds on a device"):
        cpu.resident(2)


def test_a_reset_source_that_watches_training_sees_the_resident_copies_states(engines):
    """``er`` collects the states training visits: on the resident path they come down from
    the device each step, the copies' own states (the episodes that ended excluded)."""
    _, warp = engines
    source = get_registry().get("reset_source", "er").load_factory()(warp, "gait", seed=0)
    batch = ResidentEpisodeBatch(load_task("gait"), warp, 2, reset_source=source)
    env = ResidentTorchEnv(batch, source, seed=0)
    assert batch.watched
    env.reset()
    env.rand_step()
    assert source.seen == 2
    assert np.array_equal(source.states(), batch.states)


def test_ppo_on_the_resident_environment_trains_what_the_host_path_trains(engines, tmp_path):
    """torchrl's collector and PPO run on the resident environment; a resident run stopped
    after its first iteration and resumed from the checkpoint ends, weight for weight and
    state for state, where an uninterrupted run on the host path ends (on one device): so
    the resident path trains the same policy, and its state, its worlds included, goes
    through the checkpoint."""
    _, warp = engines
    task = load_task("gait")
    config = PPOConfig(hidden=(16,), init_std=0.5)  # noisy enough that an episode ends

    def trainer(path, steps: int, host: bool = False) -> PPOTrainer:
        if host:
            env = RxrTorchEnv(EpisodeBatch(task, warp, 4), None, seed=3)
        else:
            env = ResidentTorchEnv(ResidentEpisodeBatch(task, warp, 4), None, seed=3)
        torch.manual_seed(0)  # the same initial weights, as a run seeds them
        net = ActorCritic.create(35, task.critic_size(15, 5), 15, config)
        return PPOTrainer(env, net, config, steps, 4, 1, 8, seed=3, checkpoint=path)

    whole = trainer(tmp_path / "host.pt", 32, host=True)
    whole.train()
    first = trainer(tmp_path / "resident.pt", 16)
    first.train()
    resumed = trainer(tmp_path / "resident.pt", 32)
    resumed.load()
    resumed.train()
    assert isinstance(resumed.env, ResidentTorchEnv) and whole.steps == resumed.steps == 32
    rows = lambda t: [{k: v for k, v in row.items() if k != "wall_time"} for row in t.curve]  # noqa: E731
    assert json.dumps(rows(resumed)) == json.dumps(rows(whole))  # NaN where no episode ended
    assert any(row["episodes"] > 0 for row in rows(whole))  # an episode's end went through
    assert np.array_equal(resumed.env.batch.states, whole.env.batch.states)
    after = lambda t: t.net.actor.net[-1].weight.detach()  # noqa: E731
    assert torch.equal(after(resumed), after(whole))
    assert not torch.equal(after(whole), after(trainer(tmp_path / "fresh.pt", 32)))

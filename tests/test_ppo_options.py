"""The trainer's options each do what PPOConfig says (the A/B knobs of the learning work)."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from rxr_bench.envs import EpisodeBatch, build_parts
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.training.ppo import (
    LR_RANGE,
    ActorCritic,
    GaussianActor,
    PPOConfig,
    PPOTrainer,
    rotation_rate,
    scaled_rewards,
)


def test_the_untrained_actor_holds_still_and_the_gain_is_what_does_it() -> None:
    obs = torch.randn(256, 35) * 3
    quiet = GaussianActor(35, 15, PPOConfig())
    quiet.norm.update(obs)
    assert quiet.mean_action(obs).abs().max() < 0.05
    loud = GaussianActor(35, 15, PPOConfig(actor_output_gain=1.0))
    loud.norm.update(obs)
    assert loud.mean_action(obs).abs().mean() > 0.1


def test_the_mean_action_limit_bounds_the_mean_not_the_space() -> None:
    actor = GaussianActor(35, 15, PPOConfig(actor_output_gain=100.0, action_limit=0.4))
    mean = actor.mean_action(torch.randn(64, 35))
    assert mean.abs().max() <= 0.4 + 1e-6 and mean.abs().max() > 0.39


def test_rewards_are_shaped_and_scaled_on_a_copy() -> None:
    batch = TensorDict(
        {
            "action": torch.full((2, 3, 15), 2.0),
            "next": TensorDict({"reward": torch.ones(2, 3, 1)}, batch_size=[2, 3]),
        },
        batch_size=[2, 3],
    )
    assert scaled_rewards(batch, PPOConfig(pose_penalty=0.0)) is batch
    shaped = scaled_rewards(batch, PPOConfig(action_penalty=0.1, reward_scale=0.5, pose_penalty=0))
    # the action is clipped to the space (2 -> 1): (1 - 0.1 * 1) * 0.5
    assert torch.allclose(shaped.get(("next", "reward")), torch.full((2, 3, 1), 0.45))
    assert torch.equal(batch.get(("next", "reward")), torch.ones(2, 3, 1))


def test_the_effort_penalty_charges_the_setpoint_error_after_the_step() -> None:
    observation = torch.zeros(2, 3, 35)
    observation[..., 15:30] = 0.5  # every setpoint 0.5 rad beyond its joint
    observation[1, :, 15:30] = 0.0  # the second copy: setpoints on the joints
    batch = TensorDict(
        {
            "action": torch.zeros(2, 3, 15),
            "next": TensorDict(
                {"reward": torch.ones(2, 3, 1), "observation": observation}, batch_size=[2, 3]
            ),
        },
        batch_size=[2, 3],
    )
    config = PPOConfig(effort_penalty=2.0, pose_penalty=0.0)
    shaped = scaled_rewards(batch, config).get(("next", "reward"))
    assert torch.allclose(shaped[0], torch.full((3, 1), 1.0 - 2.0 * 0.25))
    assert torch.allclose(shaped[1], torch.ones(3, 1))


def test_the_pose_penalty_charges_the_setpoints_distance_from_the_episodes_start() -> None:
    """Real MuJoCo: each step's TensorDict carries ``pose_offset``, the mean squared
    distance of the setpoints from the episode's start (zero at a reset, growing as a
    constant action moves them), and ``pose_common``, the same of the fingers' average
    offset; training's reward is the task's less ``pose_penalty`` times the one
    ``pose_common`` chooses; the task's own reward is left as it was."""
    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 2}, None)
    try:
        env = RxrTorchEnv(EpisodeBatch(task, sim, 3), None, seed=0)
        first = env.reset()
        start = env.batch.readout.target.copy()
        action = torch.zeros(3, 15)
        action[0, :3] = 0.5  # copy 0 moves finger 0's three setpoints; copy 1 holds still
        action[2, 0::3] = 0.5  # copy 2 turns every finger's roll joint together
        steps = [env.step(first.set("action", action))]
        steps.append(env.step(steps[0]["next"].set("action", action)))
        target = env.batch.readout.target
    finally:
        sim.close()
    assert float(first["pose_offset"].abs().max()) == 0.0
    offsets = [float(step["next", "pose_offset"][0]) for step in steps]
    assert 0 < offsets[0] < offsets[1]
    assert offsets[1] == pytest.approx(((target[0] - start[0]) ** 2).mean(), rel=1e-5)
    assert float(steps[1]["next", "pose_offset"][1]) == 0.0
    offset, common = (
        steps[1]["next", key][:, 0].double() for key in ("pose_offset", "pose_common")
    )
    finger_mean = (target - start).reshape(3, 5, 3).mean(1)
    assert common.numpy() == pytest.approx((finger_mean**2).mean(-1), rel=1e-5)
    # One finger alone: a fifth of its joints' offset; all fingers alike: all of it.
    assert float(common[0]) == pytest.approx(float(offset[0]) / 5, rel=1e-5)
    assert float(common[2]) == pytest.approx(float(offset[2]), rel=0.05)
    keys = ("action", ("next", "reward"), ("next", "pose_offset"), ("next", "pose_common"))
    batch = torch.stack([step.select(*keys) for step in steps], dim=1)
    shaped = scaled_rewards(batch, PPOConfig(pose_penalty=4.5)).get(("next", "reward"))
    reward = batch.get(("next", "reward"))
    assert torch.allclose(shaped, reward - 4.5 * batch.get(("next", "pose_offset")))
    assert float((reward - shaped)[0].min()) > 0 and torch.equal(shaped[1], reward[1])
    common_shaped = scaled_rewards(batch, PPOConfig(pose_penalty=4.5, pose_common=True))
    expected = reward - 4.5 * batch.get(("next", "pose_common"))
    assert torch.allclose(common_shaped.get(("next", "reward")), expected)


def test_the_adaptive_learning_rate_follows_the_kl(tmp_path) -> None:
    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 1}, None)
    try:
        batch = EpisodeBatch(task, sim, 2)
        env = RxrTorchEnv(batch, None)
        config = PPOConfig(kl_target=0.01, learning_rate=1e-3)
        net = ActorCritic.create(batch.observation_space.shape[0], batch.critic_size, 15, config)
        trainer = PPOTrainer(env, net, config, 64, 32, 1, 64, 0, tmp_path / "c.pt")
        lr = lambda: trainer.optimizer.param_groups[0]["lr"]  # noqa: E731
        trainer.adapt_learning_rate(0.05)  # above twice the target: slower
        assert lr() == pytest.approx(1e-3 / 1.5)
        trainer.adapt_learning_rate(0.01)  # within [target/2, 2 target]: unchanged
        assert lr() == pytest.approx(1e-3 / 1.5)
        for _ in range(40):
            trainer.adapt_learning_rate(0.001)  # below half: faster, up to the bound
        assert lr() == pytest.approx(LR_RANGE[1])
        fixed = PPOTrainer(env, net, PPOConfig(), 64, 32, 1, 64, 0, tmp_path / "d.pt")
        fixed.adapt_learning_rate(1.0)
        assert fixed.optimizer.param_groups[0]["lr"] == PPOConfig().learning_rate
    finally:
        sim.close()


@pytest.mark.parametrize("final_std", [0.0, 0.05])
def test_a_final_std_schedules_the_action_noise_instead_of_learning_it(
    tmp_path, final_std: float
) -> None:
    """With ``final_std`` the std follows init_std -> final_std over the run (geometric) and
    no gradient moves it; without, PPO's updates move the learned std off its start."""
    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 1}, None)
    try:
        env = RxrTorchEnv(EpisodeBatch(task, sim, 4), None, seed=0)
        config = PPOConfig(init_std=0.5, final_std=final_std)
        net = ActorCritic.create(env.batch.observation_space.shape[0], env.batch.critic_size,
                                 15, config)  # fmt: skip
        trainer = PPOTrainer(env, net, config, 256, 32, 2, 64, 0, tmp_path / "c.pt")
        seen = []
        trainer.train(lambda t, row: seen.append(float(t.net.actor.log_std.exp().mean())))
    finally:
        sim.close()
    std = net.actor.log_std.exp()
    if final_std > 0:
        expected = [0.5 * (0.1 ** (k / 2)) for k in (1, 2)]  # after 128 and 256 of 256 steps
        assert seen == pytest.approx(expected, rel=1e-5)
        assert torch.allclose(std, torch.full_like(std, 0.05))
    else:
        assert not torch.allclose(std, torch.full_like(std, 0.5))


def turn_state(sim, state, turns: int = 1):
    """``state`` with the whole scene turned ``turns`` finger spacings about the palm's z
    axis: finger i's joints and controllers in finger i + 1's place, the object's position,
    orientation and linear velocity turned (its angular velocity is in its own frame)."""
    import numpy as np

    from rxr_bench.rotations import quat_multiply

    out = state.copy()
    angle = 2 * np.pi * turns / sim.hand.n_fingers
    c, s = np.cos(angle), np.sin(angle)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    joints = np.roll(np.arange(15).reshape(5, 3), turns, axis=0).ravel()
    qpos, qvel = sim._qpos.start, sim._qvel.start
    for start in (qpos, qvel, sim._setpoint.start, sim._target.start):
        out[start : start + 15] = state[start : start + 15][joints]
    out[qpos + 15 : qpos + 18] = rz @ state[qpos + 15 : qpos + 18]
    half = np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])
    out[qpos + 18 : qpos + 22] = quat_multiply(half, state[qpos + 18 : qpos + 22])
    out[qvel + 15 : qvel + 18] = rz @ state[qvel + 15 : qvel + 18]
    return out


@pytest.mark.parametrize("setpoints", [False, True])
def test_the_finger_rotation_is_a_symmetry_of_the_real_physics_and_the_gait_reward(
    setpoints: bool,
) -> None:
    """The scene turned by one finger spacing, stepped with the relabelled actions, stays
    the turned scene: the observations relabel as ``Task.finger_rotation`` says and the
    rewards are the same (with and without the absolute setpoints observed)."""
    import numpy as np

    task, sim = build_parts("gait", "cube", "mujoco", "down", None, None)
    task.observes_setpoints = setpoints
    observation, action = task.finger_rotation(15, 5)
    start = sim.initial_state()
    batch = EpisodeBatch(task, sim, 2, "down", None)
    batch.reset(
        np.arange(2), np.random.default_rng(0), states=np.stack([start, turn_state(sim, start)])
    )
    before = batch.observe()
    assert np.abs(before[1] - before[0][observation]).max() < 1e-9
    actions = np.random.default_rng(1).uniform(-0.3, 0.3, 15)
    for _ in range(10):
        rewards, _ = batch.step(np.stack([actions, actions[action]]))
        assert rewards[1] == pytest.approx(rewards[0], abs=1e-4)
    after = batch.observe()
    assert np.abs(after[1] - after[0][observation]).max() < 1e-4
    assert np.abs(after[0] - before[0]).max() > 0.05  # the hand moved


def test_the_symmetric_actor_is_equivariant_and_the_plain_one_is_not() -> None:
    import numpy as np

    from rxr_bench.envs import load_task

    observation, action = load_task("gait").finger_rotation(15, 5)
    obs = torch.randn(64, 35) * 2
    turned = obs[:, torch.from_numpy(observation)]
    for symmetric in (True, False):
        config = PPOConfig(actor_output_gain=1.0, finger_symmetry=symmetric)
        actor = GaussianActor(35, 15, config, (observation, action))
        actor.update_norm(obs)
        with torch.no_grad():
            expected = actor.mean_action(obs)[:, torch.from_numpy(action)]
            error = (actor.mean_action(turned) - expected).abs().max().item()
        assert (error < 1e-5) if symmetric else (error > 1e-2), (symmetric, error)
    symmetric = GaussianActor(35, 15, PPOConfig(finger_symmetry=True), (observation, action))
    with torch.no_grad():
        symmetric.log_std.copy_(torch.linspace(-2.0, 0.0, 15))
    std = symmetric(obs)[1][0].detach().numpy()
    assert np.allclose(std, std[np.asarray(action)])  # one std per joint and its images
    plain = GaussianActor(35, 15, PPOConfig(finger_symmetry=True))  # a task without one
    assert plain.turns is None and plain.backs is None


def test_the_rotation_gain_pays_each_steps_clipped_turn_except_a_drops() -> None:
    """``rotation_gain`` adds gain x the step's rotation rate about +z (the change of the
    episode's accumulated rotation over the step, per second, clipped to 0.6 rad/s), and
    nothing on the step that drops the object."""
    before = torch.tensor([[0.0, 0.01, 0.5]]).unsqueeze(-1)
    after = torch.tensor([[0.01, 0.5, 0.4]]).unsqueeze(-1)
    dropped = torch.tensor([[0.0, 0.0, 1.0]]).unsqueeze(-1)
    batch = TensorDict(
        {
            "rotation_z": before,
            "next": TensorDict(
                {"reward": torch.ones(1, 3, 1), "rotation_z": after, "dropped": dropped},
                batch_size=[1, 3],
            ),
        },
        batch_size=[1, 3],
    )
    assert torch.allclose(rotation_rate(batch)[0, :, 0], torch.tensor([0.1, 0.6, 0.0]))
    config = PPOConfig(pose_penalty=0.0, rotation_gain=2.0)
    shaped = scaled_rewards(batch, config).get(("next", "reward"))
    assert torch.allclose(shaped[0, :, 0], torch.tensor([1.2, 2.2, 1.0]))
    assert scaled_rewards(batch, PPOConfig(pose_penalty=0.0)) is batch


def test_the_pose_decay_and_rise_schedule_the_pose_penalty_with_trainings_progress() -> None:
    """``pose_decay`` d: the pose penalty's weight is ``pose_penalty x (1 - d x progress)``;
    ``pose_rise`` r: it grows from 0 to its full weight at progress r; without either the
    weight is the same at every point of training."""
    offset = torch.full((1, 2, 1), 0.1)
    batch = TensorDict(
        {"next": TensorDict({"reward": torch.ones(1, 2, 1), "pose_offset": offset},
                            batch_size=[1, 2])},
        batch_size=[1, 2],
    )  # fmt: skip

    def shaped(config: PPOConfig, progress: float) -> float:
        return float(scaled_rewards(batch, config, progress).get(("next", "reward"))[0, 0])

    decaying = PPOConfig(pose_penalty=4.0, pose_decay=1.0)
    assert shaped(decaying, 0.0) == pytest.approx(1.0 - 0.4)
    assert shaped(decaying, 0.5) == pytest.approx(1.0 - 0.2)
    assert shaped(decaying, 1.0) == pytest.approx(1.0)
    constant = PPOConfig(pose_penalty=4.0)
    assert shaped(constant, 1.0) == shaped(constant, 0.0) == pytest.approx(0.6)
    rising = PPOConfig(pose_penalty=4.0, pose_rise=0.5)
    assert shaped(rising, 0.0) == pytest.approx(1.0)
    assert shaped(rising, 0.25) == pytest.approx(1.0 - 0.2)
    assert shaped(rising, 0.5) == shaped(rising, 1.0) == pytest.approx(0.6)


@pytest.mark.parametrize("setpoints", [False, True])
def test_setpoint_noise_perturbs_only_the_actors_setpoint_inputs_and_survives_a_resume(
    setpoints: bool,
) -> None:
    """With ``setpoint_noise`` the actor's observation is the exact one plus one draw per
    copy and step on every setpoint block alike (nothing else, critic exact); a partial reset
    redraws only the copies it resets, and a restored environment hands back the noisy
    observation the uninterrupted one had."""
    import numpy as np

    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 1}, None)
    task.observes_setpoints = setpoints
    try:
        env = RxrTorchEnv(EpisodeBatch(task, sim, 3), None, seed=0, setpoint_noise=0.2)
        first = env.reset()
        exact = torch.from_numpy(env.batch.observe())
        offset = (first["observation"] - exact).numpy()
        blocks = task.setpoint_inputs(15, 5)
        assert len(blocks) == 1 + setpoints
        others = np.setdiff1d(np.arange(offset.shape[1]), np.concatenate(blocks))
        assert np.abs(offset[:, others]).max() == 0
        assert 0.1 < offset[:, blocks[0]].std() < 0.3
        for block in blocks[1:]:  # the same draw on the absolute setpoints
            assert np.allclose(offset[:, block], offset[:, blocks[0]], atol=1e-6)
        assert torch.equal(
            first["critic_observation"], torch.from_numpy(env.batch.critic_observe())
        )
        after = env.rand_step(first)["next"]
        moved = (after["observation"] - torch.from_numpy(env.batch.observe())).numpy()
        assert np.abs(moved[:, blocks[0]] - offset[:, blocks[0]]).min() > 0  # redrawn
        before = env.noise.copy()
        env._reset(TensorDict({"_reset": torch.tensor([[True], [False], [False]])}, [3]))
        assert np.array_equal(env.noise[1:], before[1:]) and not np.array_equal(
            env.noise[0], before[0]
        )
        state = env.state_dict()
        current = torch.from_numpy(env.batch.observe()).clone()
        for block in blocks:
            current[:, block] += torch.from_numpy(env.noise).float()
        kept = env._step(TensorDict({"action": torch.zeros(3, 15)}, [3]))["observation"]
        restored = RxrTorchEnv(EpisodeBatch(task, sim, 3), None, seed=5, setpoint_noise=0.2)
        restored.load_state_dict(state)
        continued = restored._reset(None)["observation"]  # a resumed collector's first reset
        assert torch.allclose(continued, current, atol=1e-6)
        again = restored._step(TensorDict({"action": torch.zeros(3, 15)}, [3]))["observation"]
        assert torch.allclose(again, kept, atol=1e-6)
        quiet = RxrTorchEnv(EpisodeBatch(task, sim, 3), None, seed=0)
        assert torch.equal(quiet.reset()["observation"], torch.from_numpy(quiet.batch.observe()))
    finally:
        sim.close()

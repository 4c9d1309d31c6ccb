"""The hand, the objects and both physics backends, on the real engines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rxr_bench.build import build_simulator, load_object
from rxr_bench.checks import (
    determinism,
    hold_grasp,
    inertia_errors,
    kinematics_error,
    noisy_control,
    random_joint_configs,
)
from rxr_bench.control import setpoint_profile
from rxr_bench.errors import UnknownComponentError, UsageError
from rxr_bench.hand import HAND, finger_ik, fingertip_positions
from rxr_bench.plugins import get_registry
from rxr_bench.simulator import PhysicsParams, Simulator

OBJECTS = ["sphere", "cube", "cylinder", "cuboid", "cuboid_long", "L", "U"]
BACKENDS = ["mujoco", "pybullet"]


@pytest.fixture(scope="module")
def sims():
    cache: dict[tuple[str, str], Simulator] = {}

    def get(backend: str, obj: str) -> Simulator:
        if (backend, obj) not in cache:
            cache[backend, obj] = build_simulator(get_registry(), backend, obj)
        return cache[backend, obj]

    yield get
    for sim in cache.values():
        sim.close()


def test_fingertip_positions_agree_between_backends_for_100_configurations(sims) -> None:
    mujoco, pybullet = sims("mujoco", "cube"), sims("pybullet", "cube")
    configs = random_joint_configs(mujoco, 100, seed=7)
    worst = max(float(np.abs(mujoco.fingertips(q) - pybullet.fingertips(q)).max()) for q in configs)
    assert worst < 1e-6
    assert kinematics_error(mujoco) < 1e-6
    assert kinematics_error(pybullet) < 1e-6


@pytest.mark.parametrize("obj", OBJECTS)
def test_object_mass_and_inertia_agree_between_backends(sims, obj: str) -> None:
    (m1, i1), (m2, i2) = (
        sims("mujoco", obj).object_inertia(),
        sims("pybullet", obj).object_inertia(),
    )
    assert abs(m1 - m2) / m1 < 1e-6
    assert np.abs(i1 - i2).max() / np.abs(i1).max() < 1e-6
    for backend in BACKENDS:
        assert max(inertia_errors(sims(backend, obj))) < 1e-6


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("obj", OBJECTS)
def test_initial_grasp_holds_for_two_seconds_palm_down(sims, backend: str, obj: str) -> None:
    sim = sims(backend, obj)
    report = hold_grasp(sim, seconds=2.0)
    assert report["held"], report
    assert report["min_height"] > sim.grasp.drop_height
    assert report["tips_in_contact_start"] >= 3
    assert report["tips_in_contact_end"] >= 3
    assert report["non_tip_contacts_start"] == 0
    assert sim.params.gravity == pytest.approx(-9.81)  # the settle restored gravity


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("obj", OBJECTS)
def test_one_second_of_noisy_control_raises_no_warnings(sims, backend: str, obj: str) -> None:
    report = noisy_control(sims(backend, obj), seconds=1.0, sigma=0.1, batch=3)
    assert report == {"diverged": 0, "warnings": {}}


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_inputs_give_identical_results_and_restoring_changes_nothing(
    sims, backend: str
) -> None:
    report = determinism(sims(backend, "U"), batch=3, periods=4)
    assert report["repeat_identical"]
    assert report["restore_identical"], report


def test_divergence_is_reported_as_divergence_with_copy_and_period() -> None:
    sim = build_simulator(get_registry(), "mujoco", "cube")
    try:
        sim.initial_state()  # the grasp settles on the stable model
        sim.model.actuator_gainprm[:, 0] *= 100.0  # servos 100x stiffer: unstable
        sim.model.actuator_biasprm[:, 1] *= 100.0
        report = determinism(sim, batch=3, periods=4)
    finally:
        sim.close()
    assert report["diverged"] == [{"copy": c, "period": 0, "time_s": 0.1} for c in range(3)], report
    assert report["compared_copies"] == 0  # nothing left to call non-deterministic
    assert report["repeat_identical"] and report["restore_identical"]


def test_mujoco_warnings_are_counted_not_written_to_a_log_file(tmp_path, monkeypatch) -> None:
    import mujoco

    from rxr_bench_plugins.simulators import mujoco_backend

    monkeypatch.chdir(tmp_path)  # MuJoCo's own handler would write MUJOCO_LOG.TXT here
    sim = build_simulator(get_registry(), "mujoco", "cube")
    try:
        before = sim.warning_counts()
        data = mujoco.MjData(sim.model)
        data.qpos[0] = np.nan
        mujoco.mj_step(sim.model, data)
        after = sim.warning_counts()
    finally:
        sim.close()
    key = "Nan, Inf or huge value in QPOS at DOF N"
    assert after.get(key, 0) == before.get(key, 0) + 1, after
    assert mujoco_backend.LOGGED_WARNINGS[key] >= 1
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_mujoco_results_do_not_depend_on_thread_count_or_batch_neighbours() -> None:
    registry = get_registry()
    one = build_simulator(registry, "mujoco", "cube", options={"nthread": 0})
    two = build_simulator(registry, "mujoco", "cube", options={"nthread": 2})
    try:
        states = np.repeat(one.initial_state()[None], 4, axis=0)
        actions = one.readout(states).setpoint[:, None] + np.random.default_rng(3).normal(
            0, 0.2, (4, 3, 15)
        )
        alone = one.step(states[:1], actions[:1]).states
        batched = two.step(states, actions).states
        assert np.array_equal(alone[0], batched[0])
    finally:
        one.close()
        two.close()


def test_pybullet_restore_in_a_fresh_client_continues_exactly() -> None:
    registry = get_registry()
    a = build_simulator(registry, "pybullet", "L")
    b = build_simulator(registry, "pybullet", "L")
    try:
        start = np.repeat(a.initial_state()[None], 2, axis=0)
        actions = a.readout(start).setpoint[:, None] + np.random.default_rng(5).normal(
            0, 0.15, (2, 4, 15)
        )
        straight = a.step(start, actions).states
        resumed = b.step(straight[:, 1], actions[:, 2:]).states
        assert np.array_equal(resumed, straight[:, 2:])
    finally:
        a.close()
        b.close()


def test_divergent_states_are_reported_never_returned_as_valid(sims) -> None:
    for backend in BACKENDS:
        sim = sims(backend, "cube")
        start = sim.readout(sim.initial_state())
        exploding = sim.make_state(
            start.q[0], start.object_pos[0], start.object_quat[0], object_linvel=[1e3, 0, 0]
        )
        result = sim.step(exploding[None], start.setpoint[:, None])
        assert result.diverged.tolist() == [True], backend
        assert np.isnan(result.states).all()


def test_gravity_is_a_parameter(sims) -> None:
    sim = sims("mujoco", "sphere")
    start = sim.readout(sim.initial_state())
    q_open = sim.grasp.q_open
    free = sim.make_state(q_open, start.object_pos[0], start.object_quat[0])
    try:
        sim.set_gravity(0.0)
        floating = sim.readout(sim.step(free[None], q_open[None, None]).states[0])
        assert floating.object_pos[0, 2] == pytest.approx(start.object_pos[0, 2], abs=1e-9)
    finally:
        sim.set_gravity(-9.81)
    falling = sim.readout(sim.step(free[None], q_open[None, None]).states[0])
    assert falling.object_pos[0, 2] < start.object_pos[0, 2] - 0.04


def test_readout_reports_fingertip_contacts_and_forces(sims) -> None:
    for backend in BACKENDS:
        sim = sims(backend, "cylinder")
        grasp = sim.readout(sim.initial_state())
        assert grasp.tip_contact.all()
        # Every fingertip pushes the object towards the palm axis, and together they hold
        # its weight.
        for i in range(5):
            angle = HAND.finger_angle(i)
            radial = np.array([math.cos(angle), math.sin(angle), 0.0])
            assert grasp.tip_force[0, i] @ radial < -0.5
        weight = sim.geometry.mass * 9.81
        assert grasp.tip_force[0, :, 2].sum() == pytest.approx(weight, rel=0.15), backend


def test_mujoco_readout_is_the_same_on_the_calling_thread_and_on_the_pool(sims) -> None:
    """Small batches read out on the calling thread, large ones on the pool: the same
    numbers either way, and a NaN row stays NaN without disturbing the others."""
    from rxr_bench_plugins.simulators.mujoco_backend import SERIAL_READOUT_MAX

    sim = sims("mujoco", "cube")
    rng = np.random.default_rng(3)
    start = np.repeat(sim.initial_state()[None], 2 * SERIAL_READOUT_MAX, axis=0)
    targets = start[:, None, sim._target] + rng.uniform(-0.2, 0.2, (len(start), 3, 15))
    states = sim.step(start, targets).states[:, -1]
    states[5] = np.nan
    pooled = sim.readout(states)
    assert len(states) > SERIAL_READOUT_MAX
    for part in (slice(0, 8), slice(8, 8 + SERIAL_READOUT_MAX)):
        serial = sim.readout(states[part])
        for name in serial.__dataclass_fields__:
            assert np.array_equal(getattr(serial, name), getattr(pooled[part], name), True), name
    assert np.isnan(pooled.tip_force[5]).all() and not np.isnan(pooled.tip_force[6]).any()
    assert pooled.tip_contact[6:].any() and pooled.non_tip_contact.dtype.kind == "i"


def test_bad_input_names_the_expected_shape_or_valid_names(sims) -> None:
    sim = sims("mujoco", "cube")
    with pytest.raises(UsageError, match=r"shape \(B, 74\) or \(74,\); got \(3, 10\)"):
        sim.step(np.zeros((3, 10)), np.zeros((3, 1, 15)))
    good = sim.initial_state()[None]
    with pytest.raises(UsageError, match=r"targets must have shape \(B=1, T, 15\); got \(1, 2\)"):
        sim.step(good, np.zeros((1, 2)))
    with pytest.raises(UsageError, match="NaN"):
        sim.step(good, np.full((1, 1, 15), np.nan))
    with pytest.raises(UnknownComponentError, match="did you mean 'cube'"):
        load_object(get_registry(), "cubee")
    with pytest.raises(UsageError, match="latency must be within"):
        build_simulator(get_registry(), "mujoco", "cube", params=PhysicsParams(latency=0.5))
    with pytest.raises(UsageError, match="joint_offsets has 3 values; expected 15"):
        PhysicsParams(joint_offsets=(0.1, 0.1, 0.1)).validate(HAND)


def test_analytic_inverse_kinematics_round_trips() -> None:
    flex1, flex2 = finger_ik(radius=0.04, depth=0.075)
    q = np.zeros(15)
    q[1:3] = flex1, flex2
    tip = fingertip_positions(q)[0]
    assert math.hypot(tip[0], tip[1]) == pytest.approx(0.04, abs=1e-12)
    assert tip[2] == pytest.approx(-0.075, abs=1e-12)
    with pytest.raises(ValueError, match="unreachable"):
        finger_ik(radius=0.0, depth=0.5)


def test_setpoint_profile_applies_latency_then_the_velocity_limit() -> None:
    setpoint = np.zeros((1, 1))
    profile = setpoint_profile(
        setpoint, setpoint, np.ones((1, 2, 1)), substeps=5, physics_dt=0.1,
        velocity_limit=2.0, latency_steps=2,
    )  # fmt: skip
    # Two steps of latency (still at the old target), then 0.2 per step towards 1.
    assert profile[0, 0, :, 0].tolist() == pytest.approx([0.0, 0.0, 0.2, 0.4, 0.6])
    assert profile[0, 1, :, 0].tolist() == pytest.approx([0.8, 1.0, 1.0, 1.0, 1.0])
    unlimited = setpoint_profile(setpoint, setpoint, np.ones((1, 1, 1)), 5, 0.1)
    assert unlimited[0, 0, :, 0].tolist() == [1.0] * 5


def test_pybullet_worker_processes_give_the_inline_results() -> None:
    registry = get_registry()
    inline = build_simulator(registry, "pybullet", "cube")
    pooled = build_simulator(registry, "pybullet", "cube", options={"nworkers": 2})
    try:
        states = np.repeat(inline.initial_state()[None], 3, axis=0)
        actions = inline.readout(states).setpoint[:, None] + np.random.default_rng(9).normal(
            0, 0.1, (3, 2, 15)
        )
        assert np.array_equal(
            pooled.step(states, actions).states, inline.step(states, actions).states
        )
    finally:
        inline.close()
        pooled.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_physics_parameters_reach_the_engine(backend: str) -> None:
    registry = get_registry()
    offsets = tuple(0.05 if j % 3 == 1 else 0.0 for j in range(15))
    params = PhysicsParams(torque_limit=0.5, joint_offsets=offsets, friction_scale=0.8)
    sim = build_simulator(registry, backend, "cube", params=params)
    nominal = build_simulator(registry, backend, "cube")
    try:
        # A free hand (object out of reach, no gravity) at rest: the encoders read the
        # commanded setpoint while the joints themselves sit at setpoint + offset.
        q = sim.grasp.q_open
        far = np.array([0.0, 0.0, -1.0])
        states = []
        for s in (sim, nominal):
            s.set_gravity(0.0)
            free = s.make_state(q, far, np.array([1.0, 0, 0, 0]))
            states.append(s.step(free[None], np.repeat(q[None, None], 10, axis=1)).states[0, -1])
            s.set_gravity(-9.81)
        assert np.abs(sim.readout(states[0]).q - q).max() < 1e-3
        assert np.abs(nominal.readout(states[1]).q - q).max() < 1e-3
        assert np.abs(states[0] - states[1]).max() > 0.04  # the raw joint positions differ
        # A 1.5 rad setpoint step on every flexion-1 joint: held to 0.5 N·m the joints lag
        # the nominal hand's (3 N·m) after one control period.
        step = q.copy()
        step[1::3] += 1.5
        lag = []
        for s, start in zip((sim, nominal), states, strict=True):
            s.set_gravity(0.0)
            moved = s.readout(s.step(start[None], step[None, None]).states[0]).q[0]
            s.set_gravity(-9.81)
            lag.append(float(np.abs(step - moved)[1::3].max()))
        assert lag[0] > lag[1] + 0.1, lag
    finally:
        sim.close()
        nominal.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_push_on_the_object_moves_it_and_no_push_changes_nothing(sims, backend: str) -> None:
    """A free sphere without gravity: a 0.05 N push along +x for one period (0.1 s) moves it
    by F t² / 2m, zero forces give the unpushed states bit for bit, bad shapes are refused."""
    sim = sims(backend, "sphere")
    start = sim.readout(sim.initial_state())
    q_open = sim.grasp.q_open
    free = sim.make_state(q_open, start.object_pos[0], start.object_quat[0])[None]
    hold = q_open[None, None]
    mass, _ = sim.object_inertia()
    try:
        sim.set_gravity(0.0)
        plain = sim.step(free, hold).states
        zero = sim.step(free, hold, forces=np.zeros((1, 1, 3))).states
        pushed = sim.step(free, hold, forces=np.array([[[0.05, 0.0, 0.0]]])).states
    finally:
        sim.set_gravity(-9.81)
    assert np.array_equal(plain, zero)
    moved = sim.object_pose(pushed)[0][0, 0] - sim.object_pose(plain)[0][0, 0]
    assert moved[0] == pytest.approx(0.05 * 0.1**2 / (2 * mass), rel=0.05)
    assert np.abs(moved[1:]).max() < 1e-6
    with pytest.raises(UsageError, match=r"forces must be finite with shape \(1, 1, 3\)"):
        sim.step(free, hold, forces=np.zeros((1, 3)))


@pytest.mark.parametrize("backend", BACKENDS)
def test_torque_limit_and_friction_change_at_run_time_as_if_built_with_them(
    backend: str,
) -> None:
    registry = get_registry()
    built = build_simulator(
        registry, backend, "cube", params=PhysicsParams(torque_limit=0.5, friction_scale=0.7)
    )
    changed = build_simulator(registry, backend, "cube")
    try:
        states = np.repeat(changed.initial_state()[None], 2, axis=0)
        actions = changed.readout(states).setpoint[:, None] + np.random.default_rng(3).normal(
            0, 0.2, (2, 3, 15)
        )
        before = changed.step(states, actions).states
        changed.set_model_limits(0.5, 0.7)
        assert np.array_equal(
            changed.step(states, actions).states, built.step(states, actions).states
        )
        assert not np.array_equal(before, built.step(states, actions).states)
        changed.set_model_limits(None, 1.0)
        assert np.array_equal(changed.step(states, actions).states, before)
    finally:
        built.close()
        changed.close()

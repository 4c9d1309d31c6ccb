"""Reset sources and the G-RRT tree, on real MuJoCo physics."""

from __future__ import annotations

import hashlib
import io
import itertools
import json
import subprocess

import mujoco
import numpy as np
import pytest

from rxr_bench.build import build_simulator
from rxr_bench.envs import load_task
from rxr_bench.plugins import get_registry
from rxr_bench.resets import StabilityCheck, episode_check
from rxr_bench.task import twist_about_z
from rxr_bench.tree.cache import grow_or_load
from rxr_bench.tree.grrt import Grower, TreeParams
from rxr_bench.tree.holds import holds_path, node_holds
from rxr_bench.tree.paths import extract
from rxr_bench.tree.space import MAX_TILT
from rxr_bench.tree.store import TreeStore, tree_identity, tree_key
from tests.conftest import SCRIPTS, CliRunner

PARAMS = TreeParams(space="gait", kmax=8, seed=3)


@pytest.fixture(scope="module")
def sim():
    simulator = build_simulator(get_registry(), "mujoco", "cube")
    yield simulator
    simulator.close()


@pytest.fixture(scope="module")
def small_tree(sim):
    tree, _, _ = Grower(sim, PARAMS, "fast").grow(25)
    return tree


def test_fast_and_literal_grrt_grow_identical_trees(sim, small_tree) -> None:
    literal, _, _ = Grower(sim, PARAMS, "literal").grow(12)
    early, _, _ = Grower(sim, PARAMS, "literal_early_exit").grow(12)
    assert len(literal) == 12
    assert small_tree.truncated(12).same_nodes(literal)
    assert literal.same_nodes(early)


def test_every_tree_node_passed_the_stability_check(sim, small_tree) -> None:
    nodes = small_tree.states[1:]
    assert StabilityCheck().run(sim, nodes, early_exit=False).all()
    readout = sim.readout(nodes)
    assert (readout.non_tip_contact == 0).all()
    assert (readout.tip_contact.sum(axis=-1) >= PARAMS.min_tips).all()
    assert (np.abs(small_tree.descriptors[:, 1:]) <= MAX_TILT).all()


def test_rotation_accumulates_along_parent_links(small_tree) -> None:
    for node in range(1, len(small_tree)):
        parent = small_tree.parent[node]
        assert 0 <= parent < node
        turn = twist_about_z(small_tree.quat[parent], small_tree.quat[node])
        assert small_tree.rotation_z[node] == pytest.approx(small_tree.rotation_z[parent] + turn)


def test_a_batch_of_expansions_makes_what_single_expansions_on_the_same_tree_make(
    sim, small_tree
) -> None:
    tree = small_tree.truncated(10)
    grower = Grower(sim, PARAMS)
    batched = grower.expand_many(tree, np.random.default_rng(7), 4)
    rng = np.random.default_rng(7)
    single = [grower.expand(tree, rng) for _ in range(4)]
    assert [b is None for b in batched] == [s is None for s in single]
    assert sum(b is not None for b in batched) >= 2
    for ours, theirs in zip(batched, single, strict=True):
        if ours is not None:
            assert ours.keys() == theirs.keys()
            assert all(np.array_equal(ours[k], theirs[k]) for k in ours)


def test_another_engine_release_grows_trees_under_another_key(sim, monkeypatch) -> None:
    """MuJoCo 4.0.0 and 4.2.0 grow different cube trees from the same seed (the whole tree
    after its first diverging hold decision), so a cached tree is served only to the
    release that grew it."""
    described = sim.describe()
    assert described == {"name": "mujoco", "mujoco": mujoco.__version__}
    key = tree_key(tree_identity(sim, PARAMS))
    monkeypatch.setattr(sim, "describe", lambda: {**described, "mujoco": "0.0.1"})
    assert tree_key(tree_identity(sim, PARAMS)) != key


def test_batched_growth_is_valid_deterministic_and_resumes_exactly(sim) -> None:
    params = TreeParams(space="gait", kmax=8, seed=3, batch=4)
    assert "batch" not in PARAMS.as_dict()  # batch 1 keeps every existing tree's cache key
    assert tree_key(tree_identity(sim, params)) != tree_key(tree_identity(sim, PARAMS))
    grower = Grower(sim, params)
    whole, _, stats = grower.grow(13)
    assert 13 <= len(whole) < 13 + params.batch  # batches are never cut short
    assert stats.attempts % params.batch == 0
    assert Grower(sim, params).grow(13)[0].same_nodes(whole)
    part, rng, _ = grower.grow(6)
    assert grower.grow(13, part, rng)[0].same_nodes(whole)
    assert StabilityCheck().run(sim, whole.states[1:], early_exit=False).all()
    readout = sim.readout(whole.states[1:])
    assert (readout.non_tip_contact == 0).all()
    assert (readout.tip_contact.sum(axis=-1) >= params.min_tips).all()
    assert (np.diff(whole.attempts[1:]) > 0).all()
    with pytest.raises(ValueError, match="need the fast mode"):
        Grower(sim, params, "literal")


def test_tree_cache_loads_resumes_and_regrows_a_corrupt_file(
    sim, small_tree, tmp_path, capsys
) -> None:
    store = TreeStore(tmp_path)
    first = grow_or_load(sim, PARAMS, 10, store)
    assert first.loaded_nodes == 0 and first.tree.same_nodes(small_tree.truncated(10))
    again = grow_or_load(sim, PARAMS, 8, store)
    assert again.loaded_nodes == 8 and again.tree.same_nodes(small_tree.truncated(8))
    resumed = grow_or_load(sim, PARAMS, 25, store)
    assert resumed.loaded_nodes == 10
    assert resumed.tree.same_nodes(small_tree)  # resuming gives the tree grown in one go
    data = resumed.path.read_bytes()
    resumed.path.write_bytes(data[: len(data) // 2])  # truncate the file
    regrown = grow_or_load(sim, PARAMS, 25, store)
    assert "is corrupt" in capsys.readouterr().err
    assert regrown.loaded_nodes == 0 and regrown.tree.same_nodes(small_tree)
    meta = json.loads(store.paths(regrown.key)[1].read_text())
    assert meta["identity"]["params"]["kmax"] == 8 and meta["nodes"] == 25


def _meta_variants(record: dict) -> dict[str, object]:
    """Malformed metadata, each of which must be detected (not raise) and regrown."""
    bad_rng = {**record, "rng_state": {"bit_generator": "PCG64", "state": "x"}}
    return {
        "broken JSON": "{not json",
        "a JSON list": [record],
        "another key": {**record, "key": "0" * 24},
        "nodes as text": {**record, "nodes": "25"},
        "too many nodes": {**record, "nodes": record["nodes"] + 1},
        "no checksum": {k: v for k, v in record.items() if k != "sha256"},
        "rng state of the wrong shape": {**record, "rng_state": [1, 2, 3]},
        "rng state that does not restore": bad_rng,
    }


def test_every_malformed_cache_file_is_detected_and_regrown(
    sim, small_tree, tmp_path, capsys
) -> None:
    store = TreeStore(tmp_path)
    grown = grow_or_load(sim, PARAMS, 25, store)
    npz, meta = store.paths(grown.key)
    good_meta, good_npz = meta.read_text(), npz.read_bytes()
    variants = _meta_variants(json.loads(good_meta))
    for name, value in variants.items():
        meta.write_text(value if isinstance(value, str) else json.dumps(value))
        assert store.load(grown.key) is None, name
        assert "is corrupt" in capsys.readouterr().err, name
    # Arrays of the wrong shape, with a checksum that matches them.
    arrays = {n: getattr(small_tree, n) for n in small_tree.ARRAYS}
    for name, change in {
        "states flattened": {"states": small_tree.states.ravel()},
        "parent pointing ahead": {"parent": np.arange(1, 26)},
        "a short array": {"q": small_tree.q[:10]},
    }.items():
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **{**arrays, **change})
        npz.write_bytes(buffer.getvalue())
        record = {**json.loads(good_meta), "sha256": hashlib.sha256(buffer.getvalue()).hexdigest()}
        meta.write_text(json.dumps(record))
        assert store.load(grown.key) is None, name
        assert "is corrupt" in capsys.readouterr().err, name
    regrown = grow_or_load(sim, PARAMS, 25, store)
    assert regrown.loaded_nodes == 0 and regrown.tree.same_nodes(small_tree)
    npz.write_bytes(good_npz)
    meta.write_text(good_meta)
    assert store.load(grown.key) is not None  # the untouched files still load


def test_an_interrupted_growth_saves_its_nodes_and_resumes_to_the_same_tree(
    sim, small_tree, tmp_path
) -> None:
    store = TreeStore(tmp_path)

    def interrupt(tree, stats) -> None:
        if stats.nodes >= 12:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        grow_or_load(sim, PARAMS, 25, store, on_progress=interrupt)
    saved = store.load(tree_key(tree_identity(sim, PARAMS)))
    assert saved is not None and len(saved[0]) == 12
    resumed = grow_or_load(sim, PARAMS, 25, store)
    assert resumed.loaded_nodes == 12
    assert resumed.tree.same_nodes(small_tree)  # as if never interrupted


def test_concurrent_growers_grow_the_tree_once(tmp_path) -> None:
    command = [str(SCRIPTS / "rxr-bench"), "tree", "--object", "cube", "--nodes", "30",
               "--kmax", "4", "--hold-sample", "1", "--cache", str(tmp_path), "--json",
               "--no-progress"]  # fmt: skip
    processes = [
        subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outputs = [process.communicate(timeout=300) for process in processes]
    assert all(p.returncode == 0 for p in processes), [err for _, err in outputs]
    summaries = [json.loads(out) for out, _ in outputs]
    assert sorted(s["loaded_nodes"] for s in summaries) == [0, 30]  # one grew, one loaded
    assert summaries[0]["key"] == summaries[1]["key"]
    assert summaries[0]["max_rotation_z"] == summaries[1]["max_rotation_z"]


def test_a_run_waiting_on_a_tree_lock_says_whose(tmp_path, capsys) -> None:
    """A run that needs a tree another process holds says so, naming that process, instead
    of sitting silent for as long as the other run grows the tree."""
    import sys

    code = (
        "import time; from pathlib import Path; from rxr_bench.tree.store import TreeStore\n"
        f"with TreeStore(Path({str(tmp_path)!r})).lock('k'):\n"
        "    print('held', flush=True); time.sleep(2)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        store = TreeStore(tmp_path)
        with store.lock("other"):  # another tree's lock: no wait, nothing said
            pass
        assert capsys.readouterr().err == ""
        with store.lock("k"):  # waits out the holder's 2 s
            pass
    finally:
        holder.communicate(timeout=30)
    err = capsys.readouterr().err
    assert f"rxr-bench: waiting for tree k: PID {holder.pid} is growing or checking it" in err


def test_different_parameters_give_a_different_cache_key(sim, tmp_path) -> None:
    store = TreeStore(tmp_path)
    a = grow_or_load(sim, PARAMS, 3, store)
    b = grow_or_load(sim, TreeParams(space="gait", kmax=8, seed=4), 3, store)
    assert a.key != b.key


def test_gait_paths_take_the_most_rotated_branches(small_tree) -> None:
    paths = extract(small_tree, "gait", nodes=10)
    best = int(np.argmax(small_tree.rotation_z))
    assert paths.paths[0][-1] == best and paths.paths[0][0] == 0
    assert len(paths.nodes) >= 10 and len(set(paths.nodes.tolist())) == len(paths.nodes)
    for path in paths.paths:
        assert all(small_tree.parent[b] == a for a, b in itertools.pairwise(path))


def test_g2r_paths_run_back_to_the_root_and_reorient_uses_every_node(small_tree) -> None:
    g2r = extract(small_tree, "g2r", nodes=8)
    assert all(path[-1] == 0 for path in g2r.paths)
    reorient = extract(small_tree, "reorient", nodes=len(small_tree))
    assert reorient.nodes.tolist() == list(range(len(small_tree)))


def _source(sim, name: str, **options):
    return get_registry().get("reset_source", name).load_factory()(sim, "gait", seed=0, **options)


def test_sgs_keeps_only_stable_fingertip_grasps(sim) -> None:
    source = _source(sim, "sgs", pool=8)
    assert len(source.pool) == 8 and 0 < source.acceptance <= 1
    readout = sim.readout(source.pool)
    assert (readout.non_tip_contact == 0).all()
    assert StabilityCheck().run(sim, source.pool).all()
    quats = sim.object_pose(source.pool)[1]
    assert len({tuple(q.round(3)) for q in quats}) == 8  # different orientations


def test_explored_restarts_sample_what_the_policy_visited(sim) -> None:
    source = _source(sim, "er", capacity=4)
    rng = np.random.default_rng(0)
    assert np.array_equal(source.sample(rng, 2)[0], sim.initial_state())
    visited = np.arange(6 * sim.state_size, dtype=float).reshape(6, sim.state_size)
    source.observe(visited)
    source.observe(np.full((1, sim.state_size), np.nan))  # invalid states are ignored
    assert source.size == 4 and source.seen == 6
    drawn = source.sample(rng, 20)
    assert all(any(np.array_equal(row, v) for v in visited) for row in drawn)


def test_fixed_init_and_the_gravity_curriculum(sim) -> None:
    fi = _source(sim, "fi")
    assert np.array_equal(
        fi.sample(np.random.default_rng(0), 3), np.repeat(sim.initial_state()[None], 3, 0)
    )
    gc = _source(sim, "gc", anneal_steps=1000)
    assert [gc.gravity(s) for s in (0, 500, 1000, 5000)] == pytest.approx(
        [0.0, -4.905, -9.81, -9.81]
    )
    assert fi.gravity(10) is None


def test_tree_command_prints_statistics_and_cache_path(cli: CliRunner, tmp_path) -> None:
    result = cli(
        "tree", "--object", "cube", "--nodes", "6", "--kmax", "4", "--hold-sample", "5",
        "--cache", str(tmp_path), "--json", "--no-progress",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["nodes"] == 6 and summary["complete"]
    assert summary["cache_path"].startswith(str(tmp_path))
    assert set(summary["hold_shares"]) == {"2s", "4s", "6s"}
    resets = summary["reset_states"]
    assert resets["path_nodes"] == 6 and resets["episode_seconds"] == 20
    assert resets["sampled"] == min(5, resets["reset_states"]) and resets["holds_episode"] == 1
    # The figures are the cached tree's own, read back from the file it names.
    with np.load(summary["cache_path"], allow_pickle=False) as arrays:
        assert summary["expansions_attempted"] == int(arrays["attempts"][5])
        assert summary["max_rotation_z"] == pytest.approx(float(arrays["rotation_z"][:6].max()))
    assert len(summary["history"]["max_rotation_z"]) == 6


def test_resets_command_reports_stability_and_coverage(cli: CliRunner, tmp_path) -> None:
    result = cli(
        "resets", "--object", "cube", "--sources", "fi,rxr_tree", "--budget", "smoke",
        "--sample", "4", "--json", env={"RXR_BENCH_CACHE": str(tmp_path)},
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    sources = json.loads(result.stdout)["sources"]
    assert sources["fi"]["reset_states"] == 1 and sources["fi"]["stable"] == 1.0
    assert sources["fi"]["holds_episode"] == 1.0 and sources["fi"]["episode_seconds"] == 20
    tree = sources["rxr_tree"]
    assert tree["holds_episode"] == 1.0 and tree["sampled"] == 4
    assert tree["distinct_states"] == tree["reset_states"] <= tree["path_nodes"]
    assert sources["fi"]["yaw_coverage"] == pytest.approx(1 / 36)  # one state: one 10° bin
    # The tree's path states turn the cube through several bins (measured: 11 of 36).
    assert 3 / 36 <= tree["yaw_coverage"] <= tree["reset_states"] / 36


def test_robustness_to_action_noise_separates_holding_from_moving(sim) -> None:
    """The placed start grasps hold a whole episode with the setpoints held (sigma 0) and
    lose the object under the initial PPO noise (sigma 0.5: measured 9 of 10 dropped)."""
    from rxr_bench.reset_stats import noise_holds

    placed = np.stack([sim.placed_grasp(i) for i in range(6)])
    task = load_task("gait")
    assert noise_holds(sim, placed, task, 0.0) == 1.0
    assert noise_holds(sim, placed, task, 0.5) <= 0.5


def test_resets_noise_and_eval_set_options(cli: CliRunner, tmp_path) -> None:
    result = cli(
        "resets", "--object", "cube", "--sources", "fi", "--budget", "smoke", "--sample", "4",
        "--noise", "0,0.5", "--eval-set", "--json", env={"RXR_BENCH_CACHE": str(tmp_path)},
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    sources = json.loads(result.stdout)["sources"]
    assert sources["fi"]["holds_under_noise"]["0"] == 1.0
    assert sources["eval_set"]["reset_states"] == 10  # the smoke budget's evaluation set
    bad = cli("resets", "--object", "cube", "--noise", "0.1,lots")
    assert bad.returncode == 2 and "--noise must be comma-separated numbers" in bad.stderr


def test_unknown_reset_source_exits_2_with_did_you_mean(cli: CliRunner) -> None:
    result = cli("resets", "--object", "cube", "--sources", "sgz")
    assert result.returncode == 2
    assert (
        "unknown reset source 'sgz'; did you mean 'sgs'? valid: er, fi, gc, rxr_tree, sgs"
        in result.stderr
    )


def test_progress_bar_goes_to_stderr(tmp_path) -> None:
    import sys

    code = (
        "from rxr_bench.build import build_simulator; from rxr_bench.plugins import get_registry;"
        "from rxr_bench.tree.cache import grow_or_load; from rxr_bench.tree.grrt import TreeParams;"
        "from rxr_bench.tree.store import TreeStore; from pathlib import Path;"
        "s = build_simulator(get_registry(), 'mujoco', 'cube');"
        f"grow_or_load(s, TreeParams(kmax=4), 4, TreeStore(Path({str(tmp_path)!r})), progress=True)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    # Not a terminal: plain lines (no carriage-return bar), the last one when growth ends.
    assert "rxr-bench: G-RRT 4/4 nodes (100%)" in result.stderr and "done in" in result.stderr
    assert "\r" not in result.stderr and result.stdout == ""


# -- start states that hold a whole episode ----------------------------------------------
@pytest.fixture(scope="module")
def u_sim():
    simulator = build_simulator(get_registry(), "mujoco", "U", options={"nthread": 2})
    yield simulator
    simulator.close()


def test_episode_check_holds_for_the_tasks_episode_by_its_drop_rule(sim) -> None:
    """The episode check lasts the task's whole episode and judges a drop from where each
    state started; open fingers drop the object, the grasp keeps it."""
    task = load_task("gait")
    check = episode_check(task, sim)
    assert check.seconds == task.episode_steps * sim.hand.control_dt == 20.0
    assert check.episode_rule and check.tag == "episode-20s-c1"
    grasp = sim.initial_state()
    open_hand = sim.make_state(
        sim.grasp.q_open, *sim.object_pose(grasp), setpoint=sim.grasp.q_open,
        target=sim.grasp.q_open,
    )  # fmt: skip
    assert check.run(sim, np.stack([grasp, open_hand])).tolist() == [True, False]


def test_jitter_check_redraws_setpoints_per_state_and_drops_what_a_hold_keeps(
    sim, small_tree
) -> None:
    """Setpoint noise decides: the initial grasp holds 2 s under constant setpoints and under
    small noise, and falls under large noise; each state's noise comes from its own bytes, so
    its result does not depend on the states checked beside it; the tag names the noise."""
    grasp = sim.initial_state()
    steady = StabilityCheck(2.0, episode_rule=True)
    small = StabilityCheck(2.0, episode_rule=True, jitter=0.01, trials=2)
    large = StabilityCheck(2.0, episode_rule=True, jitter=0.1, trials=2)
    assert large.tag == "episode-2s-j0.1x2-c1" and steady.tag == "episode-2s-c1"
    assert steady.run(sim, grasp[None]).tolist() == [True]
    assert small.run(sim, grasp[None]).tolist() == [True]
    assert large.run(sim, grasp[None]).tolist() == [False]
    mixed = StabilityCheck(2.0, episode_rule=True, jitter=0.05, trials=2)
    nodes = small_tree.states[:8]
    alone = np.concatenate([mixed.run(sim, node[None]) for node in nodes])
    assert 0 < alone.sum() < len(nodes)  # some hold this noise, some fall
    assert mixed.run(sim, nodes[::-1]).tolist() == alone[::-1].tolist()
    assert mixed.run(sim, nodes).tolist() == alone.tolist()


def test_rxr_tree_hands_out_only_states_that_hold_a_whole_episode(u_sim, tmp_path, monkeypatch):
    """On the U, a tree grown under the paper's 2-s check has path nodes that fall within an
    episode; the source leaves them out (every state it hands out holds when simulated
    afresh), and with ``episode_hold`` off it hands them out."""
    monkeypatch.setenv("RXR_BENCH_CACHE", str(tmp_path))
    options = {"nodes": 80, "reset_nodes": 60, "kmax": 8}
    checked = _source(u_sim, "rxr_tree", **options)
    paper = _source(u_sim, "rxr_tree", episode_hold=False, **options)
    check = episode_check(load_task("gait"), u_sim)
    fresh = check.run(u_sim, checked.states())
    assert fresh.all() and len(checked.states()) >= 10
    assert paper.path_nodes == checked.path_nodes == len(paper.states())
    assert not check.run(u_sim, paper.states()).all()  # some 2-s states fall
    assert len(checked.states()) < len(paper.states())


def test_hold_results_are_cached_and_a_broken_cache_is_rechecked(sim, tmp_path, capsys) -> None:
    store = TreeStore(tmp_path)
    result = grow_or_load(sim, PARAMS, 12, store)
    calls = []

    class Counting(StabilityCheck):
        def run(self, sim, states, early_exit=True):
            calls.append(len(states))
            return super().run(sim, states, early_exit)

    check = Counting(4.0, episode_rule=True)
    nodes = np.arange(len(result.tree))
    first = node_holds(sim, result.tree, result.key, nodes, check, store)
    assert calls == [12]
    again = node_holds(sim, result.tree, result.key, nodes[::2], check, store)
    assert calls == [12] and np.array_equal(again, first[::2])
    smaller = result.tree.truncated(6)  # the same key's first nodes: still cached
    assert np.array_equal(node_holds(sim, smaller, result.key, nodes[:6], check, store), first[:6])
    assert calls == [12]
    holds_path(store, result.key, check).write_bytes(b"not a zip")
    rechecked = node_holds(sim, result.tree, result.key, nodes, check, store)
    assert calls == [12, 12] and np.array_equal(rechecked, first)
    assert "hold cache" in capsys.readouterr().err


def test_sgs_grasps_hold_a_whole_episode(sim) -> None:
    source = _source(sim, "sgs", pool=4)
    assert episode_check(load_task("gait"), sim).run(sim, source.pool).all()


def test_sgs_roll_noise_spreads_the_fingers_rolls(sim) -> None:
    def roll_spread(roll_noise: float) -> float:
        source = _source(sim, "sgs", pool=8, episode_hold=False, roll_noise=roll_noise)
        targets = sim.controller_targets(source.pool)
        initial = sim.controller_targets(sim.initial_state()[None])
        return float(np.abs(targets - initial)[:, 0::3].mean())  # each finger's roll joint

    narrow, wide = roll_spread(0.05), roll_spread(0.6)
    assert narrow < 0.05 and wide > 3 * narrow


def test_sgs_roll_noise_outside_0_to_pi_is_a_usage_error(sim) -> None:
    from rxr_bench.errors import UsageError

    with pytest.raises(UsageError, match="roll_noise must be within"):
        _source(sim, "sgs", pool=2, roll_noise=-0.1)

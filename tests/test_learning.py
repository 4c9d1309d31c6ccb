"""The main job end to end: every method on the smoke budget, IPT, interrupt and resume."""

from __future__ import annotations

import copy
import csv
import json
import os
import signal
import subprocess
import time
from importlib.metadata import version
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

from rxr_bench import hookimpl
from rxr_bench.budgets import Budget, get_budget, override
from rxr_bench.envs import EpisodeBatch, build_parts
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.errors import UsageError
from rxr_bench.plugins import build_registry, get_registry
from rxr_bench.pretraining import KEPT_NOTHING, PretrainContext, Pretrainer
from rxr_bench.resolve import RunRequest, resolve_run
from rxr_bench.runner import Run
from rxr_bench.specs import MethodSpec, PretrainingSpec
from rxr_bench.training.ppo import ActorCritic, GaussianActor, PPOConfig, PPOTrainer
from tests.conftest import PYBULLET_SMOKE, SCRIPTS, CliRunner, plugin_module

METHODS = ["rxr", "rxr_ipt", "sgs", "er", "fi", "fi_ipt", "gc"]
VALIDATES = ["--set", "validation_states=4", "--set", "validation_every=2048"]
"""Budget overrides that make a smoke run validate before training and every 2,048 steps."""


@pytest.fixture(scope="module")
def cache(suite_cache: Path) -> Path:
    return suite_cache


@pytest.fixture(scope="module")
def smoke_runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The smoke runs of every method, kept for the leaderboard test that follows them."""
    return tmp_path_factory.mktemp("smoke-runs")


@pytest.fixture
def shared_cache(cache: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("RXR_BENCH_CACHE", str(cache))
    return cache


def _run(
    method: str, out: Path, simulator: str = "mujoco", budget: Budget | None = None
) -> tuple[Run, dict]:
    request = RunRequest(method=method, task="gait", object="cube", simulator=simulator)
    resolved = resolve_run(get_registry(), request)
    budget = get_budget("smoke") if budget is None else budget
    run = Run.create(resolved, budget, out, progress=False, log=False)
    return run, run.execute()


def _check_run_dir(directory: Path, budget: Budget | None = None) -> list[dict]:
    budget = get_budget("smoke") if budget is None else budget
    config = json.loads((directory / "config.json").read_text())
    assert config["budget"]["name"] == budget.name and config["suite_version"]
    assert config["git_commit"]
    assert json.loads((directory / "status.json").read_text())["status"] == "complete"
    rows = list(csv.DictReader((directory / "curve.csv").open()))
    assert rows and float(rows[-1]["steps"]) >= budget.train_steps
    steps = [float(r["steps"]) for r in rows]
    assert steps == sorted(set(steps))  # no duplicated rows
    state = torch.load(directory / "checkpoint.pt", weights_only=True)
    assert state["steps"] == int(steps[-1])
    evaluation = json.loads((directory / "evaluation.json").read_text())
    assert evaluation["eval_set"]["episodes"] == budget.eval_episodes
    returns = evaluation["protocols"]["returns"]
    assert returns["episodes"] == budget.eval_episodes
    assert np.isfinite(returns["metrics"]["mean_return"])
    return rows


@pytest.mark.parametrize("method", METHODS)
def test_every_method_completes_the_smoke_budget_on_mujoco(
    method: str, shared_cache: Path, smoke_runs: Path
) -> None:
    run, summary = _run(method, smoke_runs / method)
    assert summary["train_steps_done"] >= get_budget("smoke").train_steps
    _check_run_dir(run.directory)
    uses_tree = method in ("rxr", "rxr_ipt")
    assert (run.directory / "tree.json").exists() == uses_tree
    engine = {"name": "mujoco", "mujoco": mujoco.__version__}  # the release it ran
    assert json.loads((run.directory / "simulator.json").read_text()) == engine
    assert json.loads((run.directory / "evaluation.json").read_text())["engine"] == engine
    copies = get_budget("smoke").num_envs  # the CPU engine trains on the host path
    trained_on = {"kind": "host", "device": "cpu", "copies": copies}
    assert json.loads((run.directory / "environment.json").read_text()) == trained_on
    if method.endswith("ipt"):
        figures = json.loads((run.directory / "pretraining.json").read_text())
        checked = figures["bc_closed_loop"]  # ipt v5 on: the epoch kept returned the most
        assert checked[str(figures["bc_epoch_kept"])] == max(checked.values())
        assert figures[KEPT_NOTHING] == (figures["bc_epoch_kept"] == 0)  # ipt v6
        assert Path(figures["tree_path"]).exists()


def test_leaderboard_over_the_smoke_runs(
    shared_cache: Path, smoke_runs: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from rxr_bench.cli import main

    if not any(smoke_runs.iterdir()):  # selected alone: make one run to tabulate
        _run("fi", smoke_runs / "fi")
    methods = sorted(p.name for p in smoke_runs.iterdir())
    capsys.readouterr()
    assert main(["leaderboard", str(smoke_runs)]) == 0
    markdown = capsys.readouterr().out
    blocks = markdown.split("### ")[1:]
    assert [b.splitlines()[0] for b in blocks] == [
        "gait · returns · mean_return",
        "gait · revolutions · mean_speed",
        "gait · revolutions · median_revolutions",
    ]
    for block in blocks:
        assert "budget smoke v4" in block
        lines = [line for line in block.splitlines() if line.startswith("|")]
        assert lines[0] == "| " + " | ".join(["category", "object", "simulator", *methods,
                                               "commit"]) + " |"  # fmt: skip
        assert len(lines) == 3 and lines[2].startswith("| easy | cube | mujoco | ")
        assert lines[2].count("(n=1)") == len(methods)  # one seed: no interval
    assert "Not included" not in markdown


def test_validation_chooses_the_weights_a_run_is_evaluated_with(
    shared_cache: Path, tmp_path: Path
) -> None:
    """A smoke run that validates before training and every 2,048 steps is evaluated with
    the weights that scored best on the validation states (states of their own trees, none
    of them an evaluation state), and ``evaluate`` uses the same weights."""
    from rxr_bench.evaluation.evalset import VALIDATION, build_eval_set

    directory = tmp_path / "rxr"
    budget = override(get_budget("smoke"), VALIDATES[1::2])
    request = RunRequest(method="rxr", task="gait", object="cube")
    Run.create(resolve_run(get_registry(), request), budget, directory, progress=False,
               log=False).execute()  # fmt: skip
    rows = list(csv.DictReader((directory / "validation.csv").open()))
    assert [int(float(r["steps"])) for r in rows] == [0, 2048, 3072]
    returns = [float(r["mean_return"]) for r in rows]
    best = int(float(rows[int(np.argmax(returns))]["steps"]))  # the first of equal bests
    evaluation = json.loads((directory / "evaluation.json").read_text())
    assert evaluation["weights"] == {"steps": best, "chosen_by": "validation"}
    run = Run(directory, progress=False, log=False)
    again = run.evaluate_checkpoint()
    assert again["weights"] == evaluation["weights"]
    assert again["protocols"] == evaluation["protocols"]
    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 2}, None)
    try:
        validation = build_eval_set(sim, task, "cube", budget, kind=VALIDATION)
        evaluation_set = build_eval_set(sim, task, "cube", budget)
    finally:
        sim.close()
    assert len(validation) == budget.validation_states == 4
    assert validation.tree_key != evaluation_set.tree_key
    shared = (validation.states[:, None] == evaluation_set.states[None]).all(-1)
    assert not shared.any()


def test_rxr_ipt_completes_the_smoke_budget_on_pybullet(pybullet_smoke_run: Path) -> None:
    _check_run_dir(pybullet_smoke_run, override(get_budget("smoke"), PYBULLET_SMOKE))
    engine = {"name": "pybullet", "pybullet": version("pybullet")}
    assert json.loads((pybullet_smoke_run / "simulator.json").read_text()) == engine
    assert json.loads((pybullet_smoke_run / "evaluation.json").read_text())["engine"] == engine


def test_imitation_pretraining_is_real(shared_cache: Path) -> None:
    """On the tree's pairs, cloning keeps the epoch whose policy returned the most in closed
    loop from held-out demonstrated states, scoring the untrained actor and the check epochs
    (ipt v5), and pre-trains the critic only if it kept a cloned actor. Critic pre-training
    itself lowers the value loss on held-out copies' rollouts (seed 0, at the epoch it
    keeps). The actor's normalisation comes from one batch of rollouts (ipt v4), where the
    setpoints move: from the demonstrations (v3) the setpoint inputs' variance was about 1e-6
    or less (each state observed from itself as a start: all 0), untouched it would be 1."""
    budget = override(get_budget("smoke"), ["critic_steps=6144", "bc_epochs=200"])
    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 2}, None)
    torch.manual_seed(0)  # as a run seeds torch before making its networks
    try:
        batch = EpisodeBatch(task, sim, 8)
        env = RxrTorchEnv(batch, None, seed=0)
        config = PPOConfig()
        net = ActorCritic.create(batch.observation_space.shape[0], batch.critic_size, 15, config)
        context = PretrainContext(sim, task, "gait", env, net, config, budget, seed=0)
        pretrainer = get_registry().get("pretraining", "ipt").load_factory()(context)
        figures = pretrainer.run(context)
        critic = pretrainer._pretrain_critic(context)
    finally:
        sim.close()
    assert figures["pairs"] >= 10
    # One label per state (ipt v2): no tree node with several children is an observation
    # with several labels.
    assert figures["pairs"] == figures["distinct_observations"]
    assert figures["bc_mse_floor"] < 0.01, figures
    checked = figures["bc_closed_loop"]
    assert list(checked) == ["0", "1", "2", "5", "10", "20", "50", "100", "200"], figures
    assert checked[str(figures["bc_epoch_kept"])] == max(checked.values()), figures
    assert len(set(checked.values())) > 1, figures  # cloning changed what the policy does
    assert figures["critic_pretrained"] == (figures["bc_epoch_kept"] > 0), figures
    # the critic kept did better on held-out copies' returns than the one it started as
    assert critic["critic_epoch_kept"] > 0, critic
    assert critic["critic_loss_after"] < 0.9 * critic["critic_loss_before"], critic
    assert figures["norm_steps"] == 8 * budget.rollout_steps
    setpoint_var = net.actor.norm.var[15:30]  # gait's q_setpoint - s0 inputs
    assert (setpoint_var > 1e-4).all() and (setpoint_var < 0.1).all(), setpoint_var


def _pairs(seed: int, predictable: bool) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    observations = rng.normal(size=(600, 35)).astype(np.float32)
    if predictable:
        labels = np.tanh(observations[:, :15] * 0.8 - observations[:, 15:30] * 0.5)
    else:
        labels = np.clip(rng.normal(scale=0.8, size=(600, 15)), -1, 1)
    return observations, labels.astype(np.float32)


def test_cloning_learns_what_generalises_and_stops_before_memorising_noise() -> None:
    """Behaviour cloning's early stopping (ipt v3): labels that are a function of the
    observation are learned (held-out error falls by 80 %); labels that are noise are not
    memorised (the kept epoch's held-out error is no worse than the untrained actor's, which
    200 epochs of cloning would make worse)."""
    from rxr_bench_plugins.pretraining.ipt import clone, fit, squared_error

    config = PPOConfig()
    learned = clone(GaussianActor(35, 15, config), *_pairs(0, True), epochs=60, seed=0)
    assert learned["bc_heldout_after"] < 0.2 * learned["bc_heldout_before"], learned
    noise = clone(GaussianActor(35, 15, config), *_pairs(1, False), epochs=60, seed=0)
    assert noise["bc_heldout_after"] <= noise["bc_heldout_before"], noise
    assert noise["bc_mse_before"] - noise["bc_mse_after"] < 0.1, noise  # not memorised
    # without the early stop, cloning the noise makes held-out states worse
    actor = GaussianActor(35, 15, config)
    observations, labels = map(torch.from_numpy, _pairs(1, False))
    actor.norm.update(observations[120:])
    before = squared_error(actor.mean_action, observations[:120], labels[:120])
    fit(actor.mean_action, actor.net.parameters(), observations[120:], labels[120:],
        epochs=60, batch=256, learning_rate=1e-3, seed=0)  # fmt: skip
    assert squared_error(actor.mean_action, observations[:120], labels[:120]) > before


def test_cloning_keeps_the_epoch_the_closed_loop_check_scores_best() -> None:
    """ipt v5: with a closed-loop score, the epoch kept is the one that scored best, not the
    one with the lowest held-out MSE: labels cloning learns well (held-out MSE falls by 80 %
    with the MSE's choice) are not kept when the score prefers the actor as it started, and
    the score sees the held-out states and is asked only at the check epochs."""
    from rxr_bench_plugins.pretraining.ipt import check_epochs, clone, squared_error

    config = PPOConfig()
    observations, labels = _pairs(0, True)
    start = GaussianActor(35, 15, config)
    inputs = torch.from_numpy(observations)
    untrained = start.mean_action(inputs).detach()
    asked: list[np.ndarray] = []

    def stay_put(held: np.ndarray) -> float:  # the closer to the untrained actor, the better
        asked.append(held)
        return -squared_error(actor.mean_action, inputs, untrained)

    actor = copy.deepcopy(start)
    kept = clone(actor, observations, labels, epochs=60, seed=0, closed_loop=stay_put)
    assert kept["bc_epoch_kept"] == 0, kept
    assert torch.equal(actor.mean_action(inputs), untrained)
    assert list(kept["bc_closed_loop"]) == [str(e) for e in check_epochs(60)]
    assert check_epochs(60) == [0, 1, 2, 5, 10, 20, 50, 60]
    assert len(asked) == len(check_epochs(60)) and len(asked[0]) == 120  # a fifth held out
    by_mse = clone(copy.deepcopy(start), observations, labels, epochs=60, seed=0)
    assert by_mse["bc_epoch_kept"] > 0 and "bc_closed_loop" not in by_mse
    assert by_mse["bc_heldout_after"] < 0.2 * by_mse["bc_heldout_before"], by_mse


def test_the_ipt_beta_option_scales_the_labels(shared_cache: Path) -> None:
    """``beta`` (the paper's label scale) reaches the labels: halving it halves every label
    the action bound did not clip."""
    from rxr_bench_plugins.pretraining.ipt import demonstrations

    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 2}, None)
    try:
        context = PretrainContext(sim, task, "gait", None, None, PPOConfig(),
                                  get_budget("smoke"), seed=0)  # fmt: skip
        two, one = demonstrations(context, 2.0), demonstrations(context, 1.0)
        obs2, labels2, obs1, labels1 = two.observations, two.labels, one.observations, one.labels
    finally:
        sim.close()
    assert np.array_equal(obs1, obs2)
    # Each state is observed as an episode starting there sees it (gait's start-relative
    # joints): no setpoint offset, the joints' own offsets from their setpoints.
    assert np.array_equal(obs2[:, 15:30], np.zeros_like(obs2[:, 15:30]))
    assert np.abs(obs2[:, :15]).max() > 0
    unclipped = np.abs(labels2) < 1.0
    assert unclipped.any()
    assert np.allclose(labels1[unclipped], labels2[unclipped] / 2, atol=1e-6)


def test_the_budgets_tree_alpha_grows_the_trees_ipt_imitates(shared_cache: Path) -> None:
    """``tree_alpha`` reaches IPT's trees: at 0.05 rad a tree edge's setpoint change is a
    third of the paper's 0.15, so far fewer labels (twice the change, in units of the 0.15
    rad action) reach the action bound: on the smoke tree 5 % of them instead of 53 %."""
    from rxr_bench_plugins.pretraining.ipt import demonstrations

    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 2}, None)
    saturated, keys = [], []
    try:
        for budget in (get_budget("smoke"), override(get_budget("smoke"), ["tree_alpha=0.05"])):
            context = PretrainContext(sim, task, "gait", None, None, PPOConfig(), budget, seed=0)
            demos = demonstrations(context, 2.0)
            saturated.append(float((np.abs(demos.labels) >= 1.0).mean()))
            keys.append(demos.source["tree_key"])
    finally:
        sim.close()
    assert keys[0] != keys[1]
    assert saturated[0] > 0.4 and saturated[1] < 0.15, saturated


def test_the_ipt_window_observes_each_state_from_its_ancestors_on_the_path(
    shared_cache: Path,
) -> None:
    """``window`` W: each demonstrated state is also observed as an episode started at each
    of its W - 1 nearest ancestors would see it (setpoint inputs: its setpoints less the
    ancestor's), with its one label; held-out states keep all their pairs out of training."""
    from rxr_bench_plugins.pretraining.ipt import ImitationPretraining, _split, demonstrations

    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 2}, None)
    try:
        context = PretrainContext(sim, task, "gait", None, None, PPOConfig(),
                                  get_budget("smoke"), seed=0)  # fmt: skip
        one, three = demonstrations(context, 2.0, 1), demonstrations(context, 2.0, 3)
        obs1, labels1, states1 = one.observations, one.labels, one.states
        obs3, labels3, states3 = three.observations, three.labels, three.states
    finally:
        sim.close()
    assert np.array_equal(states1, np.arange(len(obs1)))
    assert len(obs1) < len(obs3) <= 3 * len(obs1)
    assert np.array_equal(obs3[: len(obs1)], obs1)  # the window's first start: the state itself
    later = obs3[len(obs1) :]
    assert np.abs(later[:, 15:30]).max() > 0  # setpoints offset from an earlier start
    for state in np.unique(states3):
        pairs = np.flatnonzero(states3 == state)
        assert (labels3[pairs] == labels1[state]).all()
        # the joints' own tracking error is the state's, whatever the start
        tracking = obs3[pairs, :15] - obs3[pairs, 15:30]
        assert np.allclose(tracking, tracking[0], atol=1e-5)
    held, train = _split(len(obs3), 0, states3)
    assert len(held) + len(train) == len(obs3)
    assert not set(states3[held]) & set(states3[train])
    with pytest.raises(UsageError, match="window"):
        ImitationPretraining(context, window=0)


def test_collected_actions_are_the_losss_gaussian(tmp_path: Path) -> None:
    """The collectors' sampler draws from the Gaussian the loss scores: standardised draws
    are N(0, 1), and at the parameters they were drawn with the loss's log-probs equal the
    collected ones (every PPO ratio 1, nothing clipped)."""
    task, sim = build_parts("gait", "cube", "mujoco", "down", {"nthread": 2}, None)
    try:
        env = RxrTorchEnv(EpisodeBatch(task, sim, 8), None, seed=0)
        config = PPOConfig()
        torch.manual_seed(0)
        net = ActorCritic.create(env.batch.observation_space.shape[0], env.batch.critic_size,
                                 15, config)  # fmt: skip
        trainer = PPOTrainer(env, net, config, 512, 64, 1, 256, 0, tmp_path / "c.pt")
        collector = net.collector(env, 512, 512)
        batch = next(iter(collector)).reshape(-1)
        collector.shutdown()
    finally:
        sim.close()
    z = (batch["action"] - batch["loc"]) / batch["scale"]
    assert abs(float(z.mean())) < 0.05 and abs(float(z.std()) - 1.0) < 0.05
    scored = trainer.policy.log_prob(batch.clone())
    assert torch.allclose(scored, batch[trainer.policy.log_prob_key], atol=1e-4)
    with torch.no_grad():
        trainer.loss.value_estimator(batch)
        losses = trainer.loss(batch)
    assert float(losses["clip_fraction"]) == 0.0
    assert abs(float(losses["max_ratio"]) - 1.0) < 1e-4


def _curve_without_wall_time(directory: Path) -> list[dict[str, str]]:
    rows = list(csv.DictReader((directory / "curve.csv").open()))
    for row in rows:
        del row["wall_time"]  # the one column that is a clock
    return rows


def test_a_killed_run_resumes_exactly_as_if_never_interrupted(
    shared_cache: Path, tmp_path: Path
) -> None:
    """SIGKILL after a checkpoint, then --resume: the curve (every column but wall time) and
    the evaluation equal an uninterrupted run's, number for number. ``er`` because its
    reset source changes during training (the reservoir of visited states); the resumed
    run's episodes also continue mid-way (the checkpoint falls inside them)."""
    env = {**os.environ, "RXR_BENCH_CACHE": str(shared_cache)}
    base = [str(SCRIPTS / "rxr-bench"), "run", "--method", "er", "--task", "gait",
            "--object", "cube", "--budget", "smoke", "--set", "train_steps=2048",
            "--set", "validation_states=4", "--set", "validation_every=1024",
            "--set", "eval_episodes=4", "--set", "trial_seconds=3",
            "--no-progress", "--json"]  # fmt: skip
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    done = subprocess.run([*base, "--out", str(whole)], env=env, capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr
    process = subprocess.Popen([*base, "--out", str(killed)], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    steps = 0
    while process.poll() is None:  # wait for a checkpoint a few iterations in
        try:
            steps = torch.load(killed / "checkpoint.pt", weights_only=True)["steps"]
        except (OSError, RuntimeError, EOFError):
            steps = 0  # not written yet
        if steps >= 1024:
            process.send_signal(signal.SIGSTOP)  # frozen, still holding the directory
            busy = subprocess.run(
                [str(SCRIPTS / "rxr-bench"), "run", "--resume", str(killed), "--no-progress"],
                env=env, capture_output=True, text=True, timeout=120,
            )  # fmt: skip
            process.send_signal(signal.SIGKILL)
            assert busy.returncode == 2 and "is in use by another rxr-bench process" in busy.stderr
            break
        time.sleep(0.05)
    process.wait()
    assert process.returncode == -signal.SIGKILL, "the run finished before a checkpoint"
    assert 1024 <= steps < 2048
    assert json.loads((killed / "status.json").read_text())["status"] == "running"
    resumed = subprocess.run(
        [str(SCRIPTS / "rxr-bench"), "run", "--resume", str(killed), "--no-progress", "--json"],
        env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(resumed.stdout)["train_steps_done"] == 2048
    rows = _curve_without_wall_time(killed)
    assert [int(float(r["steps"])) for r in rows] == list(range(512, 2048 + 1, 512))
    assert rows == _curve_without_wall_time(whole)
    validation = (killed / "validation.csv").read_text()
    assert validation == (whole / "validation.csv").read_text()
    assert validation.count("\n") == 1 + 3  # header; steps 0, 1024, 2048
    evaluation = json.loads((killed / "evaluation.json").read_text())
    assert evaluation == json.loads((whole / "evaluation.json").read_text())


def test_sigterm_stops_a_run_as_ctrl_c_does(tmp_path: Path) -> None:
    """``kill``, ``timeout`` and schedulers send SIGTERM: the run records ``interrupted``
    and says how to resume, instead of dying with a status that still reads ``running``."""
    out = tmp_path / "run"
    process = subprocess.Popen(
        [str(SCRIPTS / "rxr-bench"), "run", "--method", "fi", "--task", "gait", "--object",
         "cube", "--budget", "smoke", "--set", "train_steps=1000000", "--no-progress",
         "--out", str(out)],
        env={**os.environ, "RXR_BENCH_CACHE": str(tmp_path / "cache")},
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not (out / "status.json").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)  # inside a stage
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    assert f"Continue with: rxr-bench run --resume {out}" in err
    assert json.loads((out / "status.json").read_text())["status"] == "interrupted"


def test_a_damaged_checkpoint_is_a_one_line_error(
    cli_inline: CliRunner, shared_cache: Path, tmp_path: Path
) -> None:
    cli = cli_inline  # in process: each refusal would otherwise cost a fresh interpreter
    out = tmp_path / "run"
    args = ["--method", "fi", "--task", "gait", "--object", "cube", "--budget", "smoke",
            "--set", "train_steps=512", "--no-progress"]  # fmt: skip
    assert cli("run", *args, "--out", str(out)).returncode == 0
    checkpoint = out / "checkpoint.pt"
    checkpoint.write_bytes(checkpoint.read_bytes()[:5000])  # cut short
    for command in (["run", "--resume", str(out)], ["evaluate", str(out)]):
        result = cli(*command)
        assert result.returncode == 1, result.stderr
        assert "Traceback" not in result.stderr, result.stderr
        message = result.stderr.strip().splitlines()[-1]  # after the stage lines
        assert message.startswith("rxr-bench ") and f"error: {checkpoint} is damaged" in message
        assert "start over" in message
    torch.save({"net": {}}, checkpoint)  # loads, but is not a whole checkpoint
    result = cli("run", "--resume", str(out))
    assert result.returncode == 1 and "missing optimizer" in result.stderr, result.stderr


def test_run_usage_errors_exit_2(cli_inline: CliRunner, tmp_path: Path) -> None:
    cli = cli_inline
    base = ["run", "--method", "fi", "--task", "gait", "--object", "cube"]
    bad_budget = cli(*base, "--budget", "smok")
    assert bad_budget.returncode == 2 and "did you mean 'smoke'?" in bad_budget.stderr
    bad_field = cli(*base, "--set", "trainsteps=5")
    assert bad_field.returncode == 2 and "unknown budget field 'trainsteps'" in bad_field.stderr
    not_a_run = cli("run", "--resume", str(tmp_path))
    assert not_a_run.returncode == 2 and "is not a run directory" in not_a_run.stderr
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "file").write_text("x")
    taken = cli(*base, "--out", str(tmp_path / "taken"))
    assert taken.returncode == 2 and "already exists" in taken.stderr
    for pair, message in [
        ("lr=1e-3", "unknown PPO field 'lr'; valid: hidden, learning_rate"),
        ("learning_rate", "--ppo 'learning_rate' must be KEY=VALUE"),
        ("gamma=1.5", "PPO field 'gamma' must be finite, above 0 and at most 1"),
        ("init_std=x", "PPO field 'init_std' expects float, got 'x'"),
        ("hidden=256,0", "PPO field 'hidden' expects comma-separated positive widths"),
        ("finger_symmetry=maybe", "PPO field 'finger_symmetry' expects bool, got 'maybe'"),
    ]:
        bad_ppo = cli(*base, "--ppo", pair)
        assert bad_ppo.returncode == 2 and message in bad_ppo.stderr, bad_ppo.stderr
        assert len(bad_ppo.stderr.strip().splitlines()) == 1
    resume_with_ppo = cli("run", "--resume", str(tmp_path / "taken"), "--ppo", "gamma=0.9")
    assert resume_with_ppo.returncode == 2 and "drop --ppo" in resume_with_ppo.stderr


def test_budget_fields_that_0_switches_off_take_0_and_the_others_refuse_it() -> None:
    """``--set grasp_share=0`` (or a validation field at 0) switches the option off, even on
    a budget whose value it already is; a size such as ``train_steps`` or ``tree_alpha`` must
    stay positive, and nothing takes a negative value."""
    small = get_budget("small")
    on = override(small, ["grasp_share=0.5", "validation_states=8", "validation_every=2048"])
    off = override(on, ["grasp_share=0", "validation_states=0", "validation_every=0"])
    assert (off.grasp_share, off.validation_states, off.validation_every) == (0.0, 0, 0)
    assert override(small, ["grasp_share=0"]) == small  # already off: still the named budget
    for pair, message in [
        ("grasp_share=-0.1", "budget field 'grasp_share' must be 0 (off) or positive"),
        ("validation_states=-1", "budget field 'validation_states' must be 0 (off) or positive"),
        ("train_steps=0", "budget field 'train_steps' must be at least 1, got 0"),
        ("tree_alpha=0", "budget field 'tree_alpha' must be positive, got '0'"),
    ]:
        with pytest.raises(UsageError, match=message.replace("(", r"\(").replace(")", r"\)")):
            override(small, [pair])


def test_ppo_overrides_are_recorded_and_used(tmp_path: Path) -> None:
    """``--ppo`` reaches the trainer (the checkpoint's actor has the asked-for widths and
    std), and both the request and the configuration record it."""
    from rxr_bench.training.ppo_config import ppo_overrides

    overrides = ppo_overrides(["hidden=64,32", "init_std=0.3", "gamma=0.99"])
    assert overrides == {"hidden": (64, 32), "init_std": 0.3}  # gamma is the default
    assert ppo_overrides(["finger_symmetry=false"]) == {"finger_symmetry": False}
    assert ppo_overrides(["finger_symmetry=1"]) == {}  # the default
    request = RunRequest(method="fi", task="gait", object="cube", ppo=overrides)
    budget = override(get_budget("smoke"), ["train_steps=512"])
    run = Run.create(resolve_run(get_registry(), request), budget, tmp_path / "r",
                     progress=False, log=False)  # fmt: skip
    run.execute()
    config = json.loads((run.directory / "config.json").read_text())
    assert config["request"]["ppo"] == {"hidden": [64, 32], "init_std": 0.3}
    assert config["ppo"]["hidden"] == [64, 32] and config["ppo"]["init_std"] == 0.3
    state = torch.load(run.directory / "checkpoint.pt", weights_only=True)["net"]["actor"]
    assert state["net.0.weight"].shape[0] == 64 and state["net.2.weight"].shape[0] == 32
    assert torch.allclose(state["log_std"].exp(), torch.tensor(0.3), atol=0.02)


def test_budget_overrides_are_recorded_as_custom() -> None:
    budget = override(get_budget("smoke"), ["train_steps=1024"])
    assert budget.name == "smoke+custom" and budget.train_steps == 1024
    assert override(get_budget("smoke"), []) is get_budget("smoke")
    with pytest.raises(UsageError, match="must be at least 1"):
        override(get_budget("smoke"), ["train_steps=0"])
    with pytest.raises(UsageError, match=r"'train_steps' expects an integer, got '0\.5'"):
        override(get_budget("smoke"), ["train_steps=0.5"])


def test_tree_alpha_override_is_a_float_that_sizes_the_training_trees() -> None:
    from rxr_bench.budgets import reset_source_sizes

    budget = override(get_budget("smoke"), ["tree_alpha=0.05"])
    assert budget.name == "smoke+custom" and budget.tree_alpha == 0.05
    assert reset_source_sizes(budget)["alpha"] == 0.05
    assert reset_source_sizes(get_budget("paper"))["alpha"] == 0.15  # the paper's
    assert reset_source_sizes(get_budget("medium"))["alpha"] == 0.05  # medium v3's
    assert reset_source_sizes(get_budget("small"))["alpha"] == 0.05  # small v5's
    for bad in ("0", "-0.1", "nan", "inf", "abc"):
        with pytest.raises(UsageError, match=r"'tree_alpha' (must be positive|expects a number)"):
            override(get_budget("smoke"), [f"tree_alpha={bad}"])


def test_a_third_party_method_runs_end_to_end(
    cli: CliRunner, example_site: Path, tmp_path: Path, shared_cache: Path
) -> None:
    result = cli(
        "run", "--method", "jittered", "--task", "gait", "--object", "cube", "--budget",
        "smoke", "--set", "train_steps=1024", "--out", str(tmp_path / "jit"), "--json",
        sites=(example_site,), env={"RXR_BENCH_CACHE": str(shared_cache)},
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    config = json.loads((tmp_path / "jit" / "config.json").read_text())
    assert config["components"]["reset_source"]["plugin"]["distribution"] == (
        "rxr-bench-example-plugin"
    )


class _MovesEverything(Pretrainer):
    """Pre-training that changes everything it can reach (the env's episodes and random
    streams through a PPO batch of rollouts, torch's stream, the actor's weights and input
    normalisation) and reports whether it kept what it made."""

    kept_nothing = True

    def __init__(self, context: PretrainContext) -> None:
        del context

    def run(self, context: PretrainContext) -> dict[str, object]:
        from rxr_bench_plugins.pretraining.ipt import observe_rollouts

        frames = observe_rollouts(context)  # IPT's own rollouts, setting the normalisation
        with torch.no_grad():
            for parameter in context.net.actor.parameters():
                parameter.add_(0.1 * torch.randn_like(parameter))
        return {KEPT_NOTHING: self.kept_nothing, "frames": frames}


class _KeepsWhatItMade(_MovesEverything):
    kept_nothing = False


def test_pretraining_that_keeps_nothing_trains_exactly_as_without_it(
    shared_cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A method whose pre-training reports KEPT_NOTHING trains and evaluates number for
    number as the same reset source without pre-training (rxr_ipt when IPT keeps the
    untrained actor is rxr); the same side effects kept (the control) change the run."""

    def register_pretraining(register) -> None:
        for name, factory in (("moves", "_MovesEverything"), ("keeps", "_KeepsWhatItMade")):
            register(PretrainingSpec(name=name, description="test", version="1",
                                     factory=f"tests.test_learning:{factory}"))  # fmt: skip

    def register_methods(register) -> None:
        for name in ("moves", "keeps"):
            register(MethodSpec(name=f"rxr_{name}", description="test",
                                reset_source="rxr_tree", pretraining=name))  # fmt: skip

    registry = build_registry(modules=[plugin_module(
        "restoretest", register_pretraining=hookimpl(register_pretraining),
        register_methods=hookimpl(register_methods))], strict=True)  # fmt: skip
    monkeypatch.setattr("rxr_bench.plugins._registry", registry)  # what the runner resolves in
    budget = override(get_budget("smoke"), ["train_steps=1024"])

    def run(method: str) -> tuple[list[str], dict]:
        request = RunRequest(method=method, task="gait", object="cube")
        directory = tmp_path / method
        Run.create(resolve_run(registry, request), budget, directory, progress=False,
                   log=False).execute()  # fmt: skip
        rows = csv.reader((directory / "curve.csv").open())
        curve = [",".join(row[:1] + row[2:]) for row in rows]
        returns = json.loads((directory / "evaluation.json").read_text())["protocols"]["returns"]
        return curve, returns["per_episode"]

    plain = run("rxr")
    assert run("rxr_moves") == plain  # wall time (column 2) aside
    assert run("rxr_keeps") != plain

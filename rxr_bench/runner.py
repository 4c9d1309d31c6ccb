"""The main job: one method on one task and object, from resets to a run directory.

Stages: build the simulator and the reset source (growing or loading the tree when the
method needs one), pre-train when the method says so, train with PPO, evaluate, and write:

    <run dir>/config.json        what was asked for, what was used (budget, components and
                                 their versions, suite version, git commit)
    <run dir>/status.json        running / interrupted / failed / complete
    <run dir>/curve.csv          steps, wall time, mean return, success rate, episode length
    <run dir>/checkpoint.pt      the latest checkpoint (weights_only-loadable)
    <run dir>/pretraining.json   what pre-training measured (methods with pretraining)
    <run dir>/tree.json          pointer to the cached tree (methods that use one)
    <run dir>/evaluation.json    the final evaluation: every protocol on the evaluation set

Every file is written atomically. The checkpoint is written after every PPO iteration and
holds the learning curve up to it, so a run killed at any moment resumes (``--resume``) from
its last iteration with no lost or duplicated rows, and reaches the same end.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import fcntl
import inspect
import io
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from importlib.metadata import version
from pathlib import Path
from typing import Any

import torch

from rxr_bench import SUITE_VERSION, __version__
from rxr_bench.atomic import write_json, write_text
from rxr_bench.budgets import Budget, reset_source_sizes
from rxr_bench.build import build_simulator
from rxr_bench.envs import EpisodeBatch, load_task
from rxr_bench.envs.resident import ResidentEpisodeBatch, ResidentTorchEnv, offers_resident_worlds
from rxr_bench.envs.torch_env import RxrTorchEnv
from rxr_bench.errors import RxrBenchError, UsageError
from rxr_bench.evaluation.evalset import VALIDATION, build_eval_set
from rxr_bench.evaluation.reference import Policy, reference_policy
from rxr_bench.plugins import get_registry
from rxr_bench.pretraining import KEPT_NOTHING, PretrainContext, Pretrainer
from rxr_bench.progress import Progress
from rxr_bench.protocols import evaluate_protocols, load_protocols
from rxr_bench.recording import Recorder
from rxr_bench.resets import ResetSource
from rxr_bench.resolve import ResolvedRun, RunRequest, resolve_run
from rxr_bench.simulator import Simulator
from rxr_bench.task import Task
from rxr_bench.training.checkpoints import read_checkpoint
from rxr_bench.training.ppo import ActorCritic, PPOTrainer, deterministic, torch_threads
from rxr_bench.training.ppo_config import ppo_config
from rxr_bench.training.validation import Validator

CURVE_FIELDS = (
    "steps",
    "wall_time",
    "mean_return",
    "success_rate",
    "episode_length",
    "mean_rotation_z",
    "episodes",
)
VALIDATION_FIELDS = ("steps", "mean_return", "drop_rate", "mean_rotation_z")
SIM_THREADS = 2
RUN_TORCH_THREADS = 1
"""torch threads while a run collects and evaluates (the simulator's pool has the cores; PPO
updates take ``ppo.LEARNING_THREADS``). Set for the run and restored after it, so a run
started in-process leaves the caller's torch as it found it: the thread count changes float
summation order, and with it every number a run computes."""


RECORDED_LIBRARIES = ("numpy", "torchrl", "tensordict")
"""Numerics libraries besides torch whose release a run records (``config.json``: the
engines record themselves in ``simulator.json``)."""


def library_versions() -> dict[str, str]:
    return {name: version(name) for name in RECORDED_LIBRARIES}


def git_commit() -> str:
    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + ("+dirty" if dirty else "")


def default_run_dir(request: RunRequest, budget: Budget) -> Path:
    name = f"{request.method}-{request.task}-{request.object}-{request.simulator}"
    return Path("runs") / f"{name}-{budget.name}-s{request.seed}"


def _options_for(spec_defaults: dict[str, Any], wanted: dict[str, Any]) -> dict[str, Any]:
    """Budget-sized options, only those the component declares."""
    return {k: v for k, v in wanted.items() if k in spec_defaults}


def pretrain(
    pretrainer: Pretrainer, context: PretrainContext, trainer: PPOTrainer
) -> dict[str, Any]:
    """Run ``pretrainer`` and return its figures; when it kept nothing
    (:data:`~rxr_bench.pretraining.KEPT_NOTHING`), put ``trainer`` back in the state it was
    in before (networks, environment, random streams: what a checkpoint restores), so that
    training goes on exactly as the method without pre-training does."""
    before = copy.deepcopy(trainer.state_dict())
    figures = pretrainer.run(context)
    if figures.get(KEPT_NOTHING):
        trainer.load_state_dict(before)
    return figures


def build_reset_source(resolved: ResolvedRun, sim, budget: Budget, seed: int, progress: bool):
    spec = resolved.reset_source.spec
    method = resolved.method.spec
    warning = resolved.unused_reset_fields_warning(budget)
    if warning:
        print(f"rxr-bench run: {warning}", file=sys.stderr, flush=True)
    wanted = {**reset_source_sizes(budget), **getattr(method, "reset_source_options", {})}
    options = _options_for(spec.defaults(), wanted)
    factory = spec.load_factory()
    extra = {"progress": progress} if "progress" in inspect.signature(factory).parameters else {}
    source = factory(sim, resolved.request.task, seed=seed, **options, **extra)
    if not isinstance(source, ResetSource):
        raise RxrBenchError(f"reset source '{spec.name}' factory returned {type(source).__name__}")
    return source, options


@dataclass
class RunOutcome:
    directory: Path
    summary: dict[str, Any]


class Run:
    """One run directory: creating it, resuming it, and carrying out the stages."""

    def __init__(
        self, directory: Path, progress: bool = True, log: bool = True, threads: int = SIM_THREADS
    ) -> None:
        self.directory = directory
        self.threads = threads
        """MuJoCo rollout threads (results do not depend on it)."""
        self.record: Path | None = None
        """MCAP file to record the evaluation episodes to."""
        self.progress = progress
        """Progress bars (tree growth, training)."""
        self.log = log
        """One line on stderr per stage."""
        self.checkpoint = directory / "checkpoint.pt"

    # -- configuration -------------------------------------------------------------------
    @classmethod
    def create(
        cls,
        resolved: ResolvedRun,
        budget: Budget,
        directory: Path,
        progress: bool = True,
        log: bool = True,
    ) -> Run:
        if directory.exists() and any(directory.iterdir()):
            raise UsageError(
                f"run directory {directory} already exists; use --resume {directory} to "
                "continue it or --out to choose another"
            )
        directory.mkdir(parents=True, exist_ok=True)
        run = cls(directory, progress, log)
        config = {
            "request": asdict(resolved.request),
            "budget": budget.as_dict(),
            "suite_version": SUITE_VERSION,
            "rxr_bench_version": __version__,
            "git_commit": git_commit(),
            "components": resolved.as_dict()["components"],
            "ppo": asdict(ppo_config(resolved.request.ppo)),
            "python": platform.python_version(),
            "torch": torch.__version__,
            "libraries": library_versions(),
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "command": " ".join(sys.argv),
        }
        write_json(directory / "config.json", config)
        run.set_status("created")
        return run

    def config(self) -> dict[str, Any]:
        path = self.directory / "config.json"
        if not path.exists():
            raise UsageError(f"{self.directory} is not a run directory (no config.json)")
        return json.loads(path.read_text())

    def set_status(self, status: str, **extra: Any) -> None:
        write_json(
            self.directory / "status.json",
            {"status": status, "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **extra},
        )

    def write_csv(self, name: str, fields: tuple[str, ...], rows: list[dict[str, float]]) -> None:
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
        write_text(self.directory / name, buffer.getvalue())

    def write_curve(self, rows: list[dict[str, float]]) -> None:
        self.write_csv("curve.csv", CURVE_FIELDS, rows)

    def write_evaluation(self, evaluation: dict[str, Any]) -> None:
        write_json(self.directory / "evaluation.json", evaluation)

    def _simulator(self, request: RunRequest):
        """The run's simulator (MuJoCo with the run's ``--threads``)."""
        options = {"nthread": self.threads} if request.simulator == "mujoco" else None
        return build_simulator(get_registry(), request.simulator, request.object, options=options)

    def load_checkpoint(self) -> dict[str, Any]:
        """The run's latest checkpoint (loaded with weights_only)."""
        if not self.checkpoint.exists():
            raise UsageError(f"{self.directory} has no checkpoint.pt to evaluate")
        return read_checkpoint(self.checkpoint)

    def require_versions(self, task: Task, config: dict[str, Any], suite_too: bool = False) -> None:
        """Refuse to run this directory's weights (``config`` its configuration) under
        another version of its task (whose observation or reward they were not trained on),
        or, with ``suite_too``, to go on training it under another suite version (another
        trainer)."""
        where = f"at the commit it records ({config.get('git_commit') or 'unknown'})"
        trained_on = config.get("components", {}).get("task", {}).get("version")
        if trained_on is not None and str(trained_on) != str(task.version):
            raise UsageError(
                f"{self.directory} was trained on task {task.name} v{trained_on}; this code "
                f"defines {task.name} v{task.version}, which its weights were not trained "
                f"on: use it {where} or train it again"
            )
        suite = config.get("suite_version")
        if suite_too and suite is not None and suite != SUITE_VERSION:
            raise UsageError(
                f"{self.directory} was made by suite v{suite}; this code is suite "
                f"v{SUITE_VERSION}, whose trainer differs: resume it {where} or start anew"
            )

    def load_net(self, task, sim, state: dict[str, Any] | None = None) -> ActorCritic:
        """The actor-critic of the checkpoint ``state`` (default: the latest one)."""
        config = self.config()
        self.require_versions(task, config)
        state = self.load_checkpoint() if state is None else state
        batch = EpisodeBatch(task, sim, 1, "down", None)
        net = ActorCritic.for_batch(batch, ppo_config(config["ppo"]))
        net.load_state_dict(state["net"])
        return net

    def policy(self, task, sim) -> tuple[Policy, int]:
        """The run's deterministic policy (numpy observations -> actions) and the training
        steps behind it: the checkpoint's mean action, or the method's reference policy."""
        policy, weights = self._policy_and_weights(task, sim)
        return policy, 0 if weights is None else weights["steps"]

    def _policy_and_weights(self, task, sim) -> tuple[Policy, dict[str, Any] | None]:
        """The policy and which weights it runs (``steps``, ``chosen_by``; None for a
        reference policy)."""
        request = RunRequest(**self.config()["request"])
        reference = getattr(get_registry().get("method", request.method), "reference_policy", None)
        if reference is not None:
            return reference_policy(reference, sim.hand.n_joints, request.seed), None
        chosen = chosen_weights(self.load_checkpoint())
        net = self.load_net(task, sim, {"net": chosen["net"]})
        return deterministic(net), {k: chosen[k] for k in ("steps", "chosen_by")}

    def evaluate_checkpoint(self, record: Path | None = None) -> dict[str, Any]:
        """Evaluate the run's latest checkpoint, or its reference policy (as ``rxr-bench
        evaluate`` does), recording the episodes to ``record`` (MCAP) when given."""
        with torch_threads(RUN_TORCH_THREADS):
            return self._evaluate_checkpoint(record)

    def _evaluate_checkpoint(self, record: Path | None) -> dict[str, Any]:
        config = self.config()
        request = RunRequest(**config["request"])
        budget = Budget(**config["budget"])
        resolve_run(get_registry(), request).require_built()
        sim = self._simulator(request)
        try:
            task = load_task(request.task, request.task_options)
            policy, weights = self._policy_and_weights(task, sim)
            evaluation = evaluate_policy(
                policy, task, sim, request, budget, self.progress, record, config
            )
            if weights is not None:
                evaluation["weights"] = weights
            return evaluation
        finally:
            sim.close()

    # -- the stages ----------------------------------------------------------------------
    @contextlib.contextmanager
    def exclusive(self) -> Iterator[None]:
        """Hold the run directory's lock: a second process (a ``--resume`` while the run is
        still going, a sweep retry) is refused instead of writing the same files."""
        with (self.directory / ".lock").open("a+") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise UsageError(
                    f"{self.directory} is in use by another rxr-bench process; wait for it "
                    "to finish or stop it, then --resume"
                ) from None
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)

    def execute(self) -> dict[str, Any]:
        with self.exclusive(), torch_threads(RUN_TORCH_THREADS):
            return self._execute()

    def _execute(self) -> dict[str, Any]:
        config = self.config()
        request = RunRequest(**config["request"])
        budget = Budget(**config["budget"])
        resolved = resolve_run(get_registry(), request)
        resolved.require_built()
        # before the status changes: a refused directory is left as it was
        task = load_task(request.task, request.task_options)
        self.require_versions(task, config, suite_too=True)
        self.set_status("running")
        try:
            summary = self._stages(resolved, budget)
        except KeyboardInterrupt:
            self.set_status("interrupted", resume=f"rxr-bench run --resume {self.directory}")
            raise
        except BaseException as exc:
            self.set_status("failed", error=f"{type(exc).__name__}: {exc}")
            raise
        self.set_status("complete", steps=summary["train_steps_done"])
        return summary

    def _stages(self, resolved: ResolvedRun, budget: Budget) -> dict[str, Any]:
        request = resolved.request
        torch.manual_seed(request.seed)
        if resolved.method.spec.reference_policy is not None:
            self._stage("evaluate")  # a reference policy: nothing to train
            evaluation = self.evaluate_checkpoint(self.record)
            self.write_curve([])
            self.write_evaluation(evaluation)
            return self._summary(request, budget, evaluation, 0, 0.0, None)
        sim = self._simulator(request)
        write_json(self.directory / "simulator.json", sim.describe())
        try:
            task = load_task(request.task, request.task_options)
            self._stage("resets")
            source, source_options = build_reset_source(
                resolved, sim, budget, request.seed, self.progress
            )
            if hasattr(source, "result"):
                tree = source.result
                write_json(
                    self.directory / "tree.json",
                    {
                        "key": tree.key,
                        "path": str(tree.path),
                        "nodes": len(tree.tree),
                        "reset_states": len(source.states()),
                        "options": source_options,
                    },
                )
            config = ppo_config(self.config()["ppo"])
            batch, env = self._training_env(
                task, sim, budget, source, request.seed, config.setpoint_noise
            )
            net = ActorCritic.for_batch(batch, config)
            trainer = PPOTrainer(
                env,
                net,
                config,
                budget.train_steps,
                budget.rollout_steps,
                budget.ppo_epochs,
                budget.minibatch,
                request.seed,
                self.checkpoint,
                *self._validation(sim, task, request, budget),
            )
            if self.checkpoint.exists():
                trainer.load()
            elif resolved.pretraining is not None:
                self._stage("pretrain")
                context = PretrainContext(
                    sim, task, request.task, env, net, config, budget, request.seed, self.progress
                )
                factory = resolved.pretraining.spec.load_factory()
                pretrainer = factory(context, **resolved.pretraining.spec.defaults())
                if not isinstance(pretrainer, Pretrainer):
                    raise RxrBenchError(
                        f"pretraining '{resolved.pretraining.spec.name}' factory returned "
                        f"{type(pretrainer).__name__}"
                    )
                figures = pretrain(pretrainer, context, trainer)
                write_json(self.directory / "pretraining.json", figures)
                trainer.save()  # step 0: a resume never repeats pre-training
            else:
                trainer.save()
            self._stage("train")
            env.set_total_steps(trainer.steps)  # schedules count PPO steps, not pre-training's
            self._train(trainer, budget)
            batch.set_training_progress(None)  # evaluate on the plain simulator
            chosen = chosen_weights(
                {"net": net.state_dict(), "steps": trainer.steps, "best": trainer.best}
            )
            net.load_state_dict(chosen["net"])  # the weights validation chose, or the last
            self._stage("evaluate")
            evaluation = evaluate_policy(
                deterministic(net),
                task,
                sim,
                request,
                budget,
                self.progress,
                self.record,
                self.config(),
            )
            evaluation["weights"] = {k: chosen[k] for k in ("steps", "chosen_by")}
            self.write_evaluation(evaluation)
        finally:
            sim.close()
        last_row = trainer.curve[-1] if trainer.curve else None
        return self._summary(request, budget, evaluation, trainer.steps, trainer.wall_time(),
                             last_row)  # fmt: skip

    def _training_env(
        self,
        task: Task,
        sim: Simulator,
        budget: Budget,
        source: ResetSource,
        seed: int,
        setpoint_noise: float = 0.0,
    ) -> tuple[EpisodeBatch | ResidentEpisodeBatch, RxrTorchEnv]:
        """The training environment: on the simulator's device when it keeps worlds there
        and the task can be scored there (:mod:`rxr_bench.envs.resident`), else on the host.
        Recorded in ``environment.json``."""
        schedule = budget.train_steps
        if offers_resident_worlds(sim, task):
            resident = ResidentEpisodeBatch(task, sim, budget.num_envs, "down", source)
            env: RxrTorchEnv = ResidentTorchEnv(resident, source, seed, schedule, setpoint_noise)
            batch: EpisodeBatch | ResidentEpisodeBatch = resident
            kind = "resident"
        else:
            batch = EpisodeBatch(task, sim, budget.num_envs, "down", source, seed)
            env = RxrTorchEnv(batch, source, seed, schedule, setpoint_noise)
            kind = "host"
        description = {"kind": kind, "device": str(env.device), "copies": budget.num_envs}
        write_json(self.directory / "environment.json", description)
        return batch, env

    def _summary(self, request: RunRequest, budget: Budget, evaluation: dict[str, Any],
                 steps: int, seconds: float, last_row: dict | None) -> dict[str, Any]:  # fmt: skip
        return {
            "run_dir": str(self.directory),
            "method": request.method,
            "task": request.task,
            "object": request.object,
            "simulator": request.simulator,
            "seed": request.seed,
            "budget": budget.name,
            "train_steps_done": steps,
            "train_seconds": seconds,
            "final_curve_row": last_row,
            "evaluation": evaluation,
        }

    def _validation(self, sim, task, request: RunRequest, budget: Budget) -> tuple[Any, int]:
        """The trainer's validator and interval (none when the budget validates nothing)."""
        if budget.validation_states <= 0 or budget.validation_every <= 0:
            return None, 0
        states = build_eval_set(
            sim, task, request.object, budget, progress=self.progress, kind=VALIDATION
        )
        return Validator(task, sim, states), budget.validation_every

    def _stage(self, name: str) -> None:
        if self.log:
            print(f"rxr-bench run: {name} ({self.directory})", file=sys.stderr, flush=True)

    def _train(self, trainer: PPOTrainer, budget: Budget) -> None:
        bar = Progress(
            budget.train_steps, "train", "step", initial=trainer.steps, enabled=self.progress
        )

        def on_iteration(t: PPOTrainer, row: dict[str, float]) -> None:
            self.write_curve(t.curve)
            if t.validation:
                self.write_csv("validation.csv", VALIDATION_FIELDS, t.validation)
            bar.update_to(min(t.steps, budget.train_steps), ret=f"{row['mean_return']:.2f}")

        try:
            self.write_curve(trainer.curve)
            trainer.train(on_iteration)
        finally:
            bar.close()


def chosen_weights(state: dict[str, Any]) -> dict[str, Any]:
    """The weights a checkpoint is evaluated with: the best on validation when the run
    validated (:mod:`rxr_bench.training.validation`), else the last; with their training
    ``steps``."""
    best = state.get("best")
    if best is not None:
        return {"net": best["net"], "steps": int(best["steps"]), "chosen_by": "validation"}
    return {"net": state["net"], "steps": int(state["steps"]), "chosen_by": "last"}


@torch.no_grad()
def evaluate_policy(
    policy: Policy,
    task,
    sim,
    request: RunRequest,
    budget: Budget,
    progress: bool = False,
    record: Path | None = None,
    metadata: dict[str, Any] | None = None,
    only: str | None = None,
) -> dict[str, Any]:
    """Every applicable protocol (or ``only`` that one) on the task's evaluation set, with
    ``policy`` (for a trained net, :func:`deterministic`: then a function of the weights and
    the evaluation set alone, the run's seed playing no part)."""
    protocols = load_protocols(request.task, budget)
    if only is not None:
        names = [p.name for p in protocols]
        if only not in names:
            raise UsageError(
                f"protocol '{only}' does not apply to the {request.task} task; valid: "
                f"{', '.join(names)}"
            )
        protocols = [p for p in protocols if p.name == only]
    eval_set = build_eval_set(sim, task, request.object, budget, progress=progress)
    recorder = None
    if record is not None:
        recorder = Recorder(
            record,
            {
                "task": request.task,
                "object": request.object,
                "simulator": request.simulator,
                "method": request.method,
                "seed": str(request.seed),
                "budget": budget.name,
                "eval_set": eval_set.describe(),
                "config": metadata or {},
            },
        )
    try:
        results = evaluate_protocols(policy, task, sim, eval_set, protocols, recorder, progress)
        if recorder is not None:
            recorder.metrics({name: r["metrics"] for name, r in results.items()})
    finally:
        if recorder is not None:
            recorder.close()
    return {"eval_set": eval_set.describe(), "engine": sim.describe(), "protocols": results}

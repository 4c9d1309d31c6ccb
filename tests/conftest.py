"""Shared fixtures: third-party plugin packages installed for real, and a CLI runner."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

import pytest

from rxr_bench.registry import PluginOrigin

PACKAGES = Path(__file__).parent / "packages"
SCRIPTS = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parent.parent
TOOL_OUTPUTS = ("__pycache__", ".pytest_cache", ".ruff_cache", ".benchmarks", ".venv", ".egg-info")
"""What the tools themselves write (bytecode, caches, the venv): not the suite's doing."""


def working_tree_changes() -> set[str] | None:
    """``git status`` of the checkout, ignored files included, less the tools' outputs
    (None outside a git checkout)."""
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "status", "--porcelain", "--ignored=matching"],
            capture_output=True, text=True, check=True,
        ).stdout  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return None
    return {
        line for line in out.splitlines()
        if not any(part in line for part in TOOL_OUTPUTS)
    }  # fmt: skip


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Under ``pytest -n N --dist loadgroup`` (as ``python3 dev.py test`` runs the suite) a
    module's tests stay on one worker, so its module fixtures (MuJoCo Warp's compiled
    kernels, a module's runs) are made once; the tests of the PyBullet smoke run, in two
    modules, share one worker and the run. Without xdist the marks do nothing. (Measured on
    2 cores: 532 s for the parallel phase; tests spread one by one, with only the costly
    fixtures' users kept together, took 560 s, as workers made the same things twice.)"""
    for item in items:
        fixtures = getattr(item, "fixturenames", ())
        group = "pybullet_smoke_run" if "pybullet_smoke_run" in fixtures else item.module.__name__
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(scope="session", autouse=True)
def no_files_in_the_working_tree() -> object:
    """Tests and the runs they start write only under temporary folders: anything new in
    the checkout (a MUJOCO_LOG.TXT, a runs/ folder, a regenerated table) fails the suite."""
    before = working_tree_changes()
    yield
    after = working_tree_changes()
    if before is not None and after is not None:
        new = sorted(after - before)
        assert not new, f"the test suite wrote into the working tree: {new}"


def pip_install_target(package: Path, target: Path) -> Path:
    """Install a plugin package with pip, as a user would, into its own site directory
    (from a copy: setuptools writes build/ and *.egg-info beside the sources)."""
    source = target.parent / f"{target.name}-source"
    shutil.copytree(package, source, ignore=shutil.ignore_patterns("build", "*.egg-info"))
    package = source
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "--no-deps",
            "--no-build-isolation",
            "--target",
            str(target),
            str(package),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    return target


@pytest.fixture(scope="session")
def example_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return pip_install_target(PACKAGES / "example_plugin", tmp_path_factory.mktemp("example"))


@pytest.fixture(scope="session")
def broken_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return pip_install_target(PACKAGES / "broken_plugin", tmp_path_factory.mktemp("broken"))


CliRunner = Callable[..., subprocess.CompletedProcess[str]]


@pytest.fixture
def cli() -> CliRunner:
    """Run the installed ``rxr-bench`` console script with extra site dirs and env."""

    def run(
        *args: str, sites: tuple[Path, ...] = (), env: dict[str, str] | None = None
    ) -> subprocess.CompletedProcess[str]:
        environment = {k: v for k, v in os.environ.items() if k != "RXR_BENCH_STRICT_PLUGINS"}
        if sites:
            environment["PYTHONPATH"] = os.pathsep.join(str(s) for s in sites)
        environment.update(env or {})
        return subprocess.run(
            [str(SCRIPTS / "rxr-bench"), *args],
            capture_output=True,
            text=True,
            env=environment,
            timeout=120,
        )

    return run


@pytest.fixture
def cli_inline(capsys: pytest.CaptureFixture[str]) -> CliRunner:
    """``rxr-bench`` run in this process (``rxr_bench.cli.main``): for usage errors, which
    need no fresh interpreter, at a fraction of a subprocess's start-up. What the console
    script itself does with an exit code is tested through :func:`cli`."""
    from rxr_bench.cli import main

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        capsys.readouterr()
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse's own usage errors
            code = exc.code if isinstance(exc.code, int) else 2
        out, err = capsys.readouterr()
        return subprocess.CompletedProcess(["rxr-bench", *args], code, out, err)

    return run


def plugin_module(name: str, **hooks: object) -> tuple[PluginOrigin, ModuleType]:
    """An in-memory plugin module with the given hook implementations."""
    module = ModuleType(name)
    for hook_name, function in hooks.items():
        setattr(module, hook_name, function)
    origin = PluginOrigin(distribution=f"{name}-dist", version="9.9", module=name, entry_point=name)
    return origin, module


PYBULLET_SMOKE = [
    "tree_nodes=12", "reset_nodes=4", "num_envs=4", "rollout_steps=64", "minibatch=128",
    "train_steps=256", "critic_steps=256", "eval_episodes=2", "eval_tree_count=1",
    "eval_tree_nodes=12", "trial_seconds=2",
]  # fmt: skip
"""The smoke budget made smaller for the tests' PyBullet runs, whose physics is ~25x slower
than MuJoCo's here: every stage still runs (tree, whole-episode checks, evaluation tree,
IPT, PPO, evaluation, revolutions), on a few states and one PPO iteration. One list for
every PyBullet test, so they share one PyBullet evaluation set in the suite's cache. The
whole-episode checks (20 s of physics per state) are most of the run: 27 of its 46 s
(profiled; with 20-node and 30-node trees and 512 training steps it took 84 s)."""


@pytest.fixture(scope="session", autouse=True)
def suite_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """One tree cache for the whole suite (``RXR_BENCH_CACHE``), never the user's: trees,
    evaluation sets and hold checks are keyed by what computes them, so tests that only
    need them share one copy (a smoke evaluation set is built once, not once per test).
    Tests of the cache itself point ``RXR_BENCH_CACHE`` at folders of their own. Under
    pytest-xdist the workers share it (the folder above each worker's own temporary folder):
    the cache's locks let concurrent processes grow a tree once, as concurrent runs do."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        cache = tmp_path_factory.getbasetemp().parent / "suite-cache"
        cache.mkdir(exist_ok=True)
    else:
        cache = tmp_path_factory.mktemp("suite-cache")
    previous = os.environ.get("RXR_BENCH_CACHE")
    os.environ["RXR_BENCH_CACHE"] = str(cache)
    yield cache
    if previous is None:
        os.environ.pop("RXR_BENCH_CACHE", None)
    else:
        os.environ["RXR_BENCH_CACHE"] = previous


@pytest.fixture(scope="session")
def pybullet_smoke_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """rxr_ipt trained and evaluated on PyBullet at ``PYBULLET_SMOKE``, in-process: the
    PyBullet pipeline test checks it and the cross-engine test evaluates it on MuJoCo."""
    from rxr_bench.budgets import get_budget, override
    from rxr_bench.plugins import get_registry
    from rxr_bench.resolve import RunRequest, resolve_run
    from rxr_bench.runner import Run

    request = RunRequest(method="rxr_ipt", task="gait", object="cube", simulator="pybullet")
    budget = override(get_budget("smoke"), PYBULLET_SMOKE)
    directory = tmp_path_factory.mktemp("runs") / "rxr_ipt-pybullet"
    run = Run.create(resolve_run(get_registry(), request), budget, directory, progress=False,
                     log=False)  # fmt: skip
    assert run.execute()["simulator"] == "pybullet"
    return directory


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A gait smoke run trained for transfer (the workflow the hardware targets are for)."""
    from rxr_bench.budgets import get_budget
    from rxr_bench.plugins import get_registry
    from rxr_bench.resolve import RunRequest, resolve_run
    from rxr_bench.runner import Run

    request = RunRequest(method="fi", task="gait", object="cube", task_options={"transfer": True})
    resolved = resolve_run(get_registry(), request)
    directory = tmp_path_factory.mktemp("runs") / "fi-smoke"
    run = Run.create(resolved, get_budget("smoke"), directory, progress=False, log=False)
    run.execute()
    return directory

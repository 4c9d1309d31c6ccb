"""Sweeps: a grid of runs on a local process pool or a Ray cluster, into one results store.

Every cell of the grid (method x task x object x seed) is one ``rxr-bench run`` in its own
process, writing its run directory under the sweep's folder, so ``rxr-bench leaderboard
<folder>`` reads the results of either engine the same way. A sweep is resumable: a cell whose
run is complete is skipped, an interrupted one resumes from its checkpoint, and a failed one
is retried up to ``retries`` times; each attempt appends to the cell's log under
``<folder>/logs/``. One failing cell never stops the others; ``<folder>/sweep.json`` and the
printed summary list every cell's outcome (``sweep.json`` names each cell's run directory and
log relative to the folder, so a moved or shipped folder still reads right). Runs that need
the same tree share it through the content-addressed tree cache, whose per-tree lock makes
concurrent runs wait for one growth (on Ray, workers must share the cache folder:
``$RXR_BENCH_CACHE`` is passed to every task).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from rxr_bench.atomic import write_text
from rxr_bench.budgets import Budget, get_budget, override
from rxr_bench.envs import parse_task_options
from rxr_bench.errors import UsageError
from rxr_bench.plugins import get_registry
from rxr_bench.resolve import RunRequest, resolve_run

ENGINES = ("local", "ray")


@dataclass(frozen=True)
class Cell:
    method: str
    task: str
    object: str
    seed: int
    simulator: str

    @property
    def name(self) -> str:
        return f"{self.method}-{self.task}-{self.object}-{self.simulator}-s{self.seed}"


@dataclass(frozen=True)
class SweepSpec:
    methods: tuple[str, ...]
    tasks: tuple[str, ...]
    objects: tuple[str, ...]
    seeds: tuple[int, ...]
    budget: str
    out: Path
    simulator: str = "mujoco"
    overrides: tuple[str, ...] = ()
    threads: int = 1
    retries: int = 1
    task_options: tuple[str, ...] = ()
    """``KEY=VALUE`` task options every cell runs with (``--task-option``)."""

    def budget_values(self) -> dict[str, Any]:
        return override(get_budget(self.budget), list(self.overrides)).as_dict()

    def directory(self, cell: Cell) -> Path:
        options = "".join(f"-{pair.replace('=', '_')}" for pair in self.task_options)
        return self.out / f"{cell.name}-{self.budget_values()['name']}{options}"

    def cells(self) -> list[Cell]:
        return [
            Cell(m, t, o, s, self.simulator)
            for t in self.tasks
            for o in self.objects
            for m in self.methods
            for s in self.seeds
        ]


@dataclass
class CellResult:
    cell: Cell
    status: str
    """complete, skipped (already complete), failed."""
    attempts: int
    directory: str
    log: str
    seconds: float
    error: str = ""


def parse_seeds(text: str) -> tuple[int, ...]:
    """``0-4`` or ``0,2,5`` (or both: ``0-2,7``)."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                first, last = (int(x) for x in part.split("-", 1))
                if last < first:
                    raise ValueError
                seeds.extend(range(first, last + 1))
            elif part.strip():
                seeds.append(int(part))
    except ValueError:
        raise UsageError(f"--seeds takes e.g. 0-4 or 0,2,5; got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise UsageError(f"--seeds needs non-negative seeds; got {text!r}")
    return tuple(dict.fromkeys(seeds))


def validate(spec: SweepSpec) -> None:
    """Every name resolves and the budget exists, before anything runs."""
    override(get_budget(spec.budget), list(spec.overrides))  # raises on a bad budget or field
    registry = get_registry()
    for cell in spec.cells():
        options = parse_task_options(cell.task, list(spec.task_options))
        request = RunRequest(
            cell.method, cell.task, cell.object, cell.simulator, cell.seed, task_options=options
        )
        resolve_run(registry, request).require_built()


def _status(directory: Path) -> str | None:
    try:
        return json.loads((directory / "status.json").read_text())["status"]
    except (OSError, ValueError, KeyError):
        return None


def cell_command(spec: SweepSpec, cell: Cell, directory: Path) -> list[str]:
    """The ``rxr-bench run`` that carries out ``cell`` (a resume if it was started)."""
    base = [sys.executable, "-m", "rxr_bench", "run"]
    tail = ["--threads", str(spec.threads), "--no-progress", "--json"]
    if (directory / "config.json").exists():
        return [*base, "--resume", str(directory), *tail]
    sets = [x for pair in spec.overrides for x in ("--set", pair)]
    sets += [x for pair in spec.task_options for x in ("--task-option", pair)]
    return [
        *base,
        "--method",
        cell.method,
        "--task",
        cell.task,
        "--object",
        cell.object,
        "--simulator",
        cell.simulator,
        "--seed",
        str(cell.seed),
        "--budget",
        spec.budget,
        *sets,
        "--out",
        str(directory),
        *tail,
    ]


def recorded_budget(values: dict[str, Any]) -> dict[str, Any]:
    """A run's recorded budget with the defaults of fields added since it was recorded (an
    unknown field, from a newer suite, is kept, so the budgets differ)."""
    known = {f.name: f for f in fields(Budget)}
    filled = {name: f.default for name, f in known.items() if f.default is not MISSING}
    return {**filled, **values}


def run_cell(spec: SweepSpec, cell: Cell, env: dict[str, str] | None = None) -> CellResult:
    """Carry out one cell in a subprocess: skip, resume or start it, retrying on failure."""
    directory = spec.directory(cell)
    log = spec.out / "logs" / f"{directory.name}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    if (directory / "config.json").exists():
        held = json.loads((directory / "config.json").read_text())["budget"]
        if recorded_budget(held) != spec.budget_values():
            return CellResult(
                cell,
                "failed",
                0,
                str(directory),
                str(log),
                0.0,
                f"{directory} holds a run of another budget ({held['name']}); choose another --out",
            )
    if _status(directory) == "complete":
        return CellResult(cell, "skipped", 0, str(directory), str(log), 0.0)
    error = ""
    for attempt in range(1, spec.retries + 2):
        command = cell_command(spec, cell, directory)
        with log.open("a") as handle:
            handle.write(f"\n=== attempt {attempt}: {' '.join(command)}\n")
            handle.flush()
            code = subprocess.call(
                command, stdout=handle, stderr=subprocess.STDOUT, env={**os.environ, **(env or {})}
            )
        if code == 0 and _status(directory) == "complete":
            return CellResult(
                cell, "complete", attempt, str(directory), str(log), time.monotonic() - started
            )
        lines = [line for line in log.read_text().splitlines() if line.strip()]
        error = lines[-1] if lines else f"exit {code}"
        if code == 2:  # a usage error does not get better by retrying
            break
    return CellResult(
        cell, "failed", attempt, str(directory), str(log), time.monotonic() - started, error
    )


def _local(spec: SweepSpec, cells: list[Cell], workers: int) -> Iterator[CellResult]:
    with ThreadPoolExecutor(max_workers=workers) as pool:  # threads: each cell is a process
        futures = [pool.submit(run_cell, spec, cell) for cell in cells]
        for future in as_completed(futures):
            yield future.result()


def check_sweep(spec: SweepSpec, engine: str, workers: int) -> None:
    """A usage error for what the sweep cannot run with, before anything runs."""
    if engine not in ENGINES:
        raise UsageError(f"unknown engine {engine!r}; valid: {', '.join(ENGINES)}")
    for flag, value, least in (
        ("--workers", workers, 1),
        ("--threads", spec.threads, 1),
        ("--retries", spec.retries, 0),
    ):
        if value < least:
            raise UsageError(f"{flag} must be at least {least}, got {value}")
    if engine == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise UsageError("--engine ray needs Ray: pip install 'rxr-bench[ray]'") from None


def _ray(
    spec: SweepSpec, cells: list[Cell], workers: int, address: str | None, gpus: float
) -> Iterator[CellResult]:
    import ray  # check_sweep has made sure it imports

    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(num_cpus=workers * spec.threads, include_dashboard=False, log_to_driver=False)
    try:
        from rxr_bench.tree.store import cache_root

        env = {"RXR_BENCH_CACHE": str(cache_root())}
        remote = ray.remote(num_cpus=spec.threads, num_gpus=gpus, max_retries=0)(run_cell)
        pending = [remote.remote(spec, cell, env) for cell in cells]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        if started_here:
            ray.shutdown()


def run_sweep(
    spec: SweepSpec,
    engine: str = "local",
    workers: int = 1,
    address: str | None = None,
    gpus: float = 0.0,
    on_result: Callable[[CellResult, int, int], None] | None = None,
) -> list[CellResult]:
    """Every cell of the grid; ``on_result(result, finished, total)`` after each."""
    check_sweep(spec, engine, workers)
    validate(spec)
    spec.out.mkdir(parents=True, exist_ok=True)
    cells = spec.cells()
    results: list[CellResult] = []
    stream = (
        _local(spec, cells, workers)
        if engine == "local"
        else _ray(spec, cells, workers, address, gpus)
    )
    try:
        for result in stream:
            results.append(result)
            write_summary(spec, engine, cells, results)
            if on_result is not None:
                on_result(result, len(results), len(cells))
    finally:
        write_summary(spec, engine, cells, results)
    order = {cell: i for i, cell in enumerate(cells)}
    return sorted(results, key=lambda r: order[r.cell])


@dataclass
class _Summary:
    spec: dict[str, Any]
    engine: str
    cells: int
    finished: list[dict[str, Any]] = field(default_factory=list)


def _relative(path: str, folder: Path) -> str:
    """``path`` relative to the sweep's folder (as written, when it lies outside it)."""
    try:
        return str(Path(path).relative_to(folder))
    except ValueError:
        return path


def write_summary(
    spec: SweepSpec, engine: str, cells: list[Cell], results: list[CellResult]
) -> None:
    summary = _Summary(
        {**asdict(spec), "out": str(spec.out)},
        engine,
        len(cells),
        [
            {
                **asdict(r),
                "cell": asdict(r.cell),
                "directory": _relative(r.directory, spec.out),
                "log": _relative(r.log, spec.out),
            }
            for r in results
        ],
    )
    write_text(spec.out / "sweep.json", json.dumps(asdict(summary), indent=2) + "\n")

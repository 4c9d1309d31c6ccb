#!/usr/bin/env python3
"""Set up the development environment and run the two project commands.

    python3 dev.py run    # the main job on the small default (creates .venv on first use)
    python3 dev.py test   # lint, format check, the test suite (two workers), the short benchmarks
    python3 dev.py bench  # the speed benchmarks in full (ratios against same-run baselines)

Each command is complete by itself on a fresh machine with nothing but Python 3.11: it creates
``.venv``, installs the project (editable) with its development and ``gpu`` extras (MuJoCo
Warp's tests run on its CPU device) at the exact versions of ``constraints.txt``, and
reinstalls only when pyproject.toml, constraints.txt or this file changes. Extra arguments
are passed to the underlying tool.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
STAMP = VENV / ".rxr-bench-installed"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
PYTHON = BIN / "python"
CONSTRAINTS = ROOT / "constraints.txt"
"""Exact versions of every dependency (``pip install -c``): a release of an engine or of a
numerics library changes what a run computes."""

# Pinned here rather than in pyproject.toml: an unpinned torch pulls a multi-GB CUDA build.
EXTRA_REQUIREMENTS: list[str] = ["torch==2.13.0"]

TEST_WORKERS = 2
"""pytest-xdist workers for the suite (the CI machine's 2 cores). Measured back to back on
December 22, the same tests: 716 s (126 s serial, then 589 s on two workers) against 831 s
in one process; most tests use both cores themselves, so two at a time run about half as
fast each."""

MAIN_JOB = ["rxr-bench", "run", "--method", "rxr_ipt", "--task", "gait", "--object", "cube"]
"""The main job on the small default budget (about 20 minutes on 2 cores)."""


def find_python311() -> str:
    if sys.version_info[:2] == (3, 11):
        return sys.executable
    found = shutil.which("python3.11")
    if found is None:
        sys.exit("dev.py: error: Python 3.11 is required (PyBullet has no wheels for 3.12+)")
    return found


def fingerprint() -> str:
    digest = hashlib.sha256()
    for path in (ROOT / "pyproject.toml", CONSTRAINTS, Path(__file__).resolve()):
        digest.update(path.read_bytes())
    return digest.hexdigest()


def call(command: list[str]) -> int:
    print("+ " + " ".join(command), flush=True)
    return subprocess.call(command, cwd=ROOT)


def ensure_env() -> None:
    if not PYTHON.exists():
        if call([find_python311(), "-m", "venv", str(VENV)]) != 0:
            sys.exit("dev.py: error: could not create .venv")
    want = fingerprint()
    if STAMP.exists() and STAMP.read_text() == want:
        return
    pip = [str(PYTHON), "-m", "pip", "install", "--disable-pip-version-check", "-q",
           "-c", str(CONSTRAINTS)]  # fmt: skip
    if EXTRA_REQUIREMENTS and call([*pip, *EXTRA_REQUIREMENTS]) != 0:
        sys.exit("dev.py: error: installing pinned requirements failed")
    if call([*pip, "-e", ".[dev,gpu]"]) != 0:  # gpu: the mujoco_warp tests run on Warp's CPU
        sys.exit("dev.py: error: installing rxr-bench failed")
    STAMP.write_text(want)


def tool(name: str) -> str:
    return str(BIN / name)


def test_phases() -> list[list[str]]:
    """The suite in two pytest sessions: the tests marked ``serial`` (timed against the wall
    clock) alone, then the rest on TEST_WORKERS pytest-xdist workers, a module per worker
    (tests/conftest.py groups them). One session when the machine has one core."""
    workers = min(TEST_WORKERS, os.cpu_count() or 1)
    if workers < 2:
        return [[]]
    return [["-m", "serial"], ["-m", "not serial", "-n", str(workers), "--dist", "loadgroup"]]


def run_tests(extra: list[str]) -> int:
    for check in (["ruff", "check", "."], ["ruff", "format", "--check", "."]):
        code = call([tool(check[0]), *check[1:]])
        if code != 0:
            print(f"dev.py: {' '.join(check)} failed (exit {code})", file=sys.stderr)
            return code
    failed = 0
    for phase in [extra] if extra else test_phases():  # with arguments, the caller chose
        code = call([tool("pytest"), *phase])
        if code == 5:
            print("dev.py: error: pytest collected no tests", file=sys.stderr)
        failed = failed or code  # every phase runs; the first failure is the exit status
    if failed or extra:
        return failed
    return run_benchmarks(short=True)


def run_benchmarks(short: bool, extra: tuple[str, ...] = ()) -> int:
    """The speed benchmarks; short mode (as CI runs them) keeps their JSON report in
    .benchmarks/short.json."""
    env = {**os.environ, "RXR_BENCH_SHORT": "1"} if short else None
    report = ROOT / ".benchmarks" / ("short.json" if short else "full.json")
    report.parent.mkdir(exist_ok=True)
    command = [tool("pytest"), "benchmarks", "-s", "-q", f"--benchmark-json={report}", *extra]
    print(("+ RXR_BENCH_SHORT=1 " if short else "+ ") + " ".join(command), flush=True)
    code = subprocess.call(command, cwd=ROOT, env=env)
    if code == 5:
        print("dev.py: error: pytest collected no benchmarks", file=sys.stderr)
    elif code != 0:
        print(f"dev.py: speed benchmarks failed (exit {code}); report {report}", file=sys.stderr)
    return code


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in ("run", "test", "bench"):
        print(__doc__.strip().splitlines()[0], file=sys.stderr)
        print("usage: python3 dev.py {run,test,bench} [ARGS...]", file=sys.stderr)
        return 2
    ensure_env()
    command, extra = argv[0], argv[1:]
    if command == "test":
        return run_tests(extra)
    if command == "bench":
        return run_benchmarks(short=False, extra=tuple(extra))
    return call([tool(MAIN_JOB[0]), *MAIN_JOB[1:], *extra])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

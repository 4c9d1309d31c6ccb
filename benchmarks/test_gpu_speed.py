"""MuJoCo Warp on a GPU against the MuJoCo CPU backend on the same machine (skipped without a
CUDA device, and without the gpu extra). The full set of figures is
``benchmarks/gpu_speed.py``; this checks the one a regression would move first."""

from __future__ import annotations

import importlib.util
import os

import pytest

from benchmarks.conftest import short
from benchmarks.gpu_speed import physics
from rxr_bench.build import build_simulator
from rxr_bench.plugins import get_registry

if importlib.util.find_spec("warp") is None:
    pytest.skip("the gpu extra is not installed", allow_module_level=True)

import warp as wp

if not wp.get_cuda_device_count():
    pytest.skip("no CUDA device: the GPU speed benchmark needs one", allow_module_level=True)

WORLDS = 1024 if short() else 4096
FLOOR = 1.0
"""MuJoCo Warp at WORLDS worlds against the CPU engine on every core, physics steps/s: the
GPU must at least beat the CPU. A chosen floor, not yet a measured one: no GPU was lent to
the session that wrote this, so the issue's goal (1e6 steps/s on one H100) is printed, not
asserted; raise the floor to 0.75 of the lowest best once GPU runs are recorded."""


def test_warp_physics_beats_the_cpu_engine_on_the_same_machine() -> None:
    registry = get_registry()
    threads = os.cpu_count() or 1
    cpu = build_simulator(registry, "mujoco", "cube", options={"nthread": threads})
    warp = build_simulator(registry, "mujoco_warp", "cube", options={"device": "cuda"})
    try:
        ours, theirs = physics(warp, WORLDS), physics(cpu, max(16, threads))
    finally:
        cpu.close()
        warp.close()
    print(f"\nphysics steps/s: warp {ours:,.0f} ({WORLDS} worlds), cpu {theirs:,.0f} "
          f"({threads} threads): x{ours / theirs:.1f}; goal 1e6")  # fmt: skip
    assert ours / theirs >= FLOOR

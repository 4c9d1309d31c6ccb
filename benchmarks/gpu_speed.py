"""The mujoco_warp backend against the MuJoCo CPU backend, measured in one run on one machine.

    python benchmarks/gpu_speed.py [--device auto|cpu|cuda:N] [--quick] [--out FILE.json]

The figures the GPU physics issue asks for, each with its goal:

- ``physics``: physics steps/s of the batched step (one control period of noisy setpoints
  from the cube's grasp) for the CPU engine on every core, and for MuJoCo Warp at each
  world count (goal: at least 1e6 on one H100);
- ``grrt``: G-RRT nodes/s growing the same gait tree (``K_max`` 16, one expansion at a time,
  the suite's) on each backend, and on MuJoCo Warp with 16 expansions of ``K_max`` 1024
  drawn together (``TreeParams.batch``: the paper's 16 x 1024 parallel samples, another
  tree, the width a GPU can use) (goal: 100x the CPU backend's);
- ``environment``: environment steps/s of the batched gait environment (random actions,
  fixed-grasp resets, readout every step, as PPO collects) at each copy count, on the host
  path (states up and results down every period) and resident (the worlds, readouts,
  rewards and observations on the device: :mod:`rxr_bench.envs.resident`; on a CUDA device
  each period one captured CUDA graph);
- ``ppo``: PPO environment steps/s of whole training iterations (collection and updates)
  at the largest copy count, resident (the networks on the device too, as a run trains on
  ``mujoco_warp``) and on the host path, and the wall time of the paper's gait budget
  (convergence within 50M steps, the paper's fig. 5) projected from the resident rate
  (goal: under an hour on one GPU).

Before the speeds it checks that the resident environment (its period one captured CUDA
graph, torch and Warp on their own streams) scores the host path's rewards from the same
states and actions (``resident_max_reward_difference``, verdict ``resident_agrees``): on
Warp's CPU device they agree to float64 rounding (6e-17), which the tests check to 1e-9, and
their physics states to the bit; the CUDA path was written
without a GPU to run it on, and this is its first check there.

Without a CUDA device it runs on Warp's CPU device: ``--quick`` sizes check that the
script works, not the speed (the CPU engine is far faster there). The JSON report is
written atomically. ``benchmarks/test_gpu_speed.py`` runs the physics figure under pytest
and skips without a GPU.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from rxr_bench.atomic import write_json
from rxr_bench.build import build_simulator
from rxr_bench.envs import EpisodeBatch, load_task
from rxr_bench.plugins import get_registry
from rxr_bench.tree.grrt import Grower, TreeParams

PAPER_GAIT_STEPS = 50_000_000
"""The paper's finger-gaiting runs converge within 50M environment steps (sec. 7)."""
AGREEMENT = 1e-4
"""Largest reward difference per step the resident path may show against the host path on
the same device (see :func:`resident_agreement`)."""
GOALS = {"physics_steps_per_s": 1e6, "grrt_speedup": 100.0, "paper_gait_hours": 1.0}


def sizes(quick: bool, cuda: bool) -> dict[str, Any]:
    if quick:
        return {"worlds": [8, 32], "envs": [8], "nodes": 3, "wide": (16, 2), "ppo_envs": 8,
                "ppo_steps": 32}  # fmt: skip
    if not cuda:
        return {"worlds": [16, 64], "envs": [16, 64], "nodes": 8, "wide": (16, 4),
                "ppo_envs": 64, "ppo_steps": 32}  # fmt: skip
    return {
        "worlds": [1024, 4096, 16384],
        "envs": [1024, 4096],
        "nodes": 64,
        "wide": (1024, 16),
        "ppo_envs": 4096,
        "ppo_steps": 32,
    }


def best_of(function, rounds: int = 3) -> float:
    """The fastest of ``rounds`` calls (after one warm-up call), seconds."""
    function()
    times = []
    for _ in range(rounds):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return min(times)


def physics(sim, worlds: int) -> float:
    states = np.repeat(sim.initial_state()[None], worlds, axis=0)
    rng = np.random.default_rng(0)
    setpoints = sim.readout(states[:1]).setpoint[:, None] + rng.normal(0, 0.1, (worlds, 1, 15))
    setpoints = sim.hand.clip_to_ranges(setpoints)
    seconds = best_of(lambda: sim.step(states, setpoints))
    return worlds * sim.hand.substeps / seconds


def grrt(sim, nodes: int, kmax: int, batch: int = 1) -> float:
    grower = Grower(sim, TreeParams(space="gait", kmax=kmax, seed=11, batch=batch))
    grower.root_tree()  # the initial grasp settles outside the timing
    return grower.grow(nodes + 1)[2].nodes_per_second


def gait_batch(sim, copies: int, resident: bool) -> tuple[Any, Any]:
    """The gait batch of ``copies`` from the fixed grasp (``fi``), and its reset source: on
    the host path, or with ``resident`` on the simulator's device."""
    from rxr_bench.envs.resident import ResidentEpisodeBatch

    task = load_task("gait")
    source = get_registry().get("reset_source", "fi").load_factory()(sim, "gait", seed=0)
    kind = ResidentEpisodeBatch if resident else EpisodeBatch
    return kind(task, sim, copies, "down", source), source


def environment(sim, copies: int, periods: int = 5, resident: bool = False) -> float:
    """Environment steps/s of the batched gait environment: on the host path, or with
    ``resident`` on the simulator's device (:mod:`rxr_bench.envs.resident`; actions drawn
    there too)."""
    import torch

    batch, _ = gait_batch(sim, copies, resident)
    rng = np.random.default_rng(0)
    if resident:
        draw = lambda: torch.rand(copies, 15, device=batch.device) * 0.2 - 0.1  # noqa: E731
    else:
        draw = lambda: rng.uniform(-0.1, 0.1, (copies, 15))  # noqa: E731
    batch.reset(np.arange(copies), rng)

    def run() -> None:
        for _ in range(periods):
            batch.step(draw())
        if resident and batch.device.type == "cuda":
            torch.cuda.synchronize()

    return copies * periods / best_of(run, rounds=2)


def resident_agreement(sim, copies: int = 8, periods: int = 6) -> float:
    """Largest reward difference between the resident environment (its period a captured
    graph on a CUDA device) and the host path, from the same states with the same actions on
    the same device: 6e-17 on Warp's CPU device (float64 rounding;
    ``tests/test_mujoco_warp.py`` bounds it by 1e-9); on a GPU, where the solver's atomics
    may reorder sums, a few 1e-6 at most, else the resident path's stream ordering or its
    graph is wrong."""
    import torch

    from rxr_bench.envs.resident import ResidentEpisodeBatch

    task = load_task("gait")
    host, resident = EpisodeBatch(task, sim, copies), ResidentEpisodeBatch(task, sim, copies)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(periods):
        actions = rng.normal(0, 0.3, (copies, 15)).clip(-1, 1)
        reward, _ = host.step(actions)
        theirs, _ = resident.step(torch.from_numpy(actions).to(resident.device))
        worst = max(worst, float(np.abs(theirs.cpu().numpy() - reward).max()))
    return worst


def ppo(sim, copies: int, rollout_steps: int, resident: bool = False) -> float:
    """PPO environment steps/s of two whole iterations (collection and updates), the
    networks beside the environment (on the device with ``resident``)."""
    import torch

    from rxr_bench.envs.resident import ResidentTorchEnv
    from rxr_bench.envs.torch_env import RxrTorchEnv
    from rxr_bench.training.ppo import ActorCritic, PPOTrainer
    from rxr_bench.training.ppo_config import PPOConfig

    torch.set_num_threads(max(1, (os.cpu_count() or 1)))
    batch, source = gait_batch(sim, copies, resident)
    env = (ResidentTorchEnv if resident else RxrTorchEnv)(batch, source, seed=0)
    config = PPOConfig()
    net = ActorCritic.create(batch.observation_space.shape[0], batch.critic_size, 15, config)
    frames = copies * rollout_steps
    with tempfile.TemporaryDirectory() as folder:
        trainer = PPOTrainer(
            env, net, config, 2 * frames, rollout_steps, 4, max(64, frames // 4), 0,
            Path(folder) / "checkpoint.pt",
        )  # fmt: skip
        started = time.perf_counter()
        trainer.train()
        seconds = time.perf_counter() - started
    return trainer.steps / seconds


def measure(device: str, quick: bool) -> dict[str, Any]:
    registry = get_registry()
    threads = os.cpu_count() or 1
    cpu = build_simulator(registry, "mujoco", "cube", options={"nthread": threads})
    warp = build_simulator(registry, "mujoco_warp", "cube", options={"device": device})
    cuda = bool(warp.device.is_cuda)
    plan = sizes(quick, cuda)
    report: dict[str, Any] = {
        "device": str(warp.device),
        "device_name": getattr(warp.device, "name", str(warp.device)),
        "cpu_threads": threads,
        "quick": quick,
        "goals": GOALS,
    }
    print(f"device {report['device_name']}, CPU engine on {threads} threads", flush=True)
    report["resident_max_reward_difference"] = resident_agreement(warp)
    print(f"resident against host path: rewards within {report['resident_max_reward_difference']}")
    cpu_physics = physics(cpu, max(plan["worlds"][0], threads))
    warp_physics = {w: physics(warp, w) for w in plan["worlds"]}
    report["physics"] = {"cpu_steps_per_s": cpu_physics, "warp_steps_per_s": warp_physics}
    print(f"physics steps/s: cpu {cpu_physics:,.0f}, warp {warp_physics}", flush=True)
    nodes = plan["nodes"]
    cpu_nodes, warp_nodes = grrt(cpu, nodes, 16), grrt(warp, nodes, 16)
    wide = grrt(warp, nodes, *plan["wide"])
    report["grrt"] = {
        "nodes": nodes,
        "cpu_nodes_per_s": cpu_nodes,
        "warp_nodes_per_s": warp_nodes,
        "wide": {"kmax": plan["wide"][0], "batch": plan["wide"][1], "nodes_per_s": wide},
        "speedup": warp_nodes / cpu_nodes,
        "wide_speedup": wide / cpu_nodes,
    }
    print(f"G-RRT nodes/s: cpu {cpu_nodes:.2f}, warp {warp_nodes:.2f}, wide {wide:.2f}")
    report["environment"] = {
        "cpu_steps_per_s": environment(cpu, plan["envs"][0]),
        "warp_steps_per_s": {c: environment(warp, c) for c in plan["envs"]},
        "warp_resident_steps_per_s": {c: environment(warp, c, resident=True) for c in plan["envs"]},
    }
    print(f"environment steps/s: {report['environment']}", flush=True)
    host_rate = ppo(warp, plan["ppo_envs"], plan["ppo_steps"])
    rate = ppo(warp, plan["ppo_envs"], plan["ppo_steps"], resident=True)
    cpu_rate = ppo(cpu, 16, plan["ppo_steps"])
    report["ppo"] = {
        "copies": plan["ppo_envs"],
        "warp_env_steps_per_s": rate,
        "warp_host_path_env_steps_per_s": host_rate,
        "cpu_env_steps_per_s_16_copies": cpu_rate,
        "paper_gait_steps": PAPER_GAIT_STEPS,
        "paper_gait_hours_warp": PAPER_GAIT_STEPS / rate / 3600,
        "paper_gait_hours_cpu": PAPER_GAIT_STEPS / cpu_rate / 3600,
    }
    print(f"PPO env steps/s: warp resident {rate:,.0f}, host path {host_rate:,.0f} "
          f"({plan['ppo_envs']} copies), cpu {cpu_rate:,.0f}")  # fmt: skip
    best = max(warp_physics.values())
    report["verdict"] = {
        "resident_agrees": report["resident_max_reward_difference"] <= AGREEMENT,
        "physics_steps_per_s": best >= GOALS["physics_steps_per_s"],
        "grrt_speedup": report["grrt"]["wide_speedup"] >= GOALS["grrt_speedup"],
        "paper_gait_hours": report["ppo"]["paper_gait_hours_warp"] <= GOALS["paper_gait_hours"],
    }
    cpu.close()
    warp.close()
    return report


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="auto", help="Warp device (default: auto)")
    parser.add_argument("--quick", action="store_true", help="tiny sizes: check the script")
    parser.add_argument("--out", type=Path, default=Path("gpu_speed.json"), help="JSON report")
    args = parser.parse_args(argv)
    report = measure(args.device, args.quick)
    write_json(args.out, json.loads(json.dumps(report, default=str)))
    print(f"wrote {args.out}: {report['verdict']}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""The speed benchmarks can fail: slowing a hot path on purpose drops its ratio below the
floor (the benchmarks themselves run in CI, in short mode, after the tests)."""

from __future__ import annotations

import time

import pytest

from benchmarks import test_env_speed, test_evaluation_speed
from rxr_bench.envs import EpisodeBatch


def test_a_slower_environment_step_fails_its_benchmark(monkeypatch: pytest.MonkeyPatch) -> None:
    ratio, _ = test_env_speed.measure_against_bare_rollout(steps=5, rounds=2)
    original = EpisodeBatch.step

    def slow_step(self, actions):
        time.sleep(0.05)  # ~5x a 16-copy step: clear of the ratio's run-to-run spread
        return original(self, actions)

    monkeypatch.setattr(EpisodeBatch, "step", slow_step)
    slowed, _ = test_env_speed.measure_against_bare_rollout(steps=5, rounds=2)
    assert slowed < 0.6 * ratio
    assert slowed < test_env_speed.ROLLOUT_FLOOR


def test_a_slower_evaluation_fails_its_benchmark(monkeypatch: pytest.MonkeyPatch) -> None:
    import rxr_bench.protocols as protocols

    original = protocols.EpisodeBatch.observe

    def slow_observe(self):
        time.sleep(0.02)
        return original(self)

    monkeypatch.setattr(protocols.EpisodeBatch, "observe", slow_observe)
    slowed, _ = test_evaluation_speed.measure(steps=10)
    assert slowed < test_evaluation_speed.FLOOR

"""Third-party packages installed with pip take the same discovery path a user's package does."""

from __future__ import annotations

import json
from pathlib import Path

from tests.conftest import CliRunner


def test_an_installed_plugin_adds_components_that_plugins_lists(
    cli: CliRunner, example_site: Path
) -> None:
    result = cli("plugins", "--json", sites=(example_site,))
    assert result.returncode == 0, result.stderr
    listing = json.loads(result.stdout)
    (resets,) = [r for r in listing["components"]["reset_source"] if r["name"] == "jittered_fi"]
    assert resets["plugin"]["distribution"] == "rxr-bench-example-plugin"
    assert resets["plugin"]["version"] == "0.1.0"
    assert resets["built"] is True
    assert resets["options"] == [
        {"name": "sigma", "type": "float", "default": 0.05, "help": resets["options"][0]["help"]}
    ]
    names = [r["name"] for r in listing["components"]["reset_source"]]
    assert {"rxr_tree", "sgs", "er", "fi", "gc"} <= set(names)


def test_run_uses_the_third_party_method_and_reset_source_by_name(
    cli: CliRunner, example_site: Path
) -> None:
    result = cli(
        "run",
        *("--method", "jittered", "--task", "gait", "--object", "cube", "--dry-run", "--json"),
        sites=(example_site,),
    )
    assert result.returncode == 0, result.stderr
    components = json.loads(result.stdout)["components"]
    assert components["method"]["plugin"]["distribution"] == "rxr-bench-example-plugin"
    assert components["reset_source"]["name"] == "jittered_fi"
    assert components["reset_source"]["built"] is True


def test_the_example_reset_source_factory_loads_lazily(example_site: Path) -> None:
    import subprocess
    import sys

    code = (
        "import sys, numpy as np; from rxr_bench.plugins import get_registry;"
        "from rxr_bench.build import build_simulator;"
        "spec = get_registry().get('reset_source', 'jittered_fi');"
        "assert 'rxr_bench_example_plugin.resets' not in sys.modules;"
        "sim = build_simulator(get_registry(), 'mujoco', 'cube');"
        "source = spec.load_factory()(sim, 'gait', seed=1, sigma=0.0);"
        "states = source.sample(np.random.default_rng(0), 3);"
        "grasp = sim.readout(sim.initial_state()); got = sim.readout(states);"
        "print(states.shape == (3, sim.state_size) and np.allclose(got.q, grasp.q)"
        " and np.allclose(got.object_pos, grasp.object_pos))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(example_site), "PATH": ""},
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "True"


def test_the_third_party_method_is_refused_on_a_task_its_source_does_not_serve(
    cli: CliRunner, example_site: Path
) -> None:
    result = cli(
        "run", "--method", "jittered", "--task", "g2r", "--object", "cube", sites=(example_site,)
    )
    assert result.returncode == 2
    assert "reset source 'jittered_fi' serves only gait" in result.stderr


def test_a_plugin_that_raises_on_import_is_listed_as_failed_and_the_rest_work(
    cli: CliRunner, example_site: Path, broken_site: Path
) -> None:
    result = cli("plugins", "--json", sites=(example_site, broken_site))
    assert result.returncode == 0
    listing = json.loads(result.stdout)
    (broken,) = [p for p in listing["plugins"] if p["status"] == "failed"]
    assert broken["distribution"] == "rxr-bench-broken-plugin"
    assert "a_dependency_that_is_not_installed" in broken["error"]
    assert any(r["name"] == "jittered_fi" for r in listing["components"]["reset_source"])
    assert len(listing["components"]["method"]) == 10
    warnings = [line for line in result.stderr.splitlines() if "rxr-bench-broken-plugin" in line]
    assert len(warnings) == 1


def test_strict_mode_exits_non_zero_naming_the_broken_package(
    cli: CliRunner, broken_site: Path
) -> None:
    result = cli("plugins", sites=(broken_site,), env={"RXR_BENCH_STRICT_PLUGINS": "1"})
    assert result.returncode == 1
    assert "rxr-bench-broken-plugin" in result.stderr
    assert "Traceback" not in result.stderr

"""The command line, through the installed console script."""

from __future__ import annotations

import json

import pytest

from tests.conftest import CliRunner
from tests.test_plugins import BUILTIN_NAMES


def test_plugins_json_lists_every_builtin_by_kind_as_loaded(cli: CliRunner) -> None:
    result = cli("plugins", "--json")
    assert result.returncode == 0, result.stderr
    listing = json.loads(result.stdout)
    for kind, names in BUILTIN_NAMES.items():
        rows = listing["components"][kind]
        assert [row["name"] for row in rows] == names
        for row in rows:
            assert row["status"] == "loaded"
            assert row["plugin"]["distribution"] == "rxr-bench"
            assert row["plugin"]["version"]
    assert {p["status"] for p in listing["plugins"]} == {"loaded"}


def test_plugins_text_listing_groups_by_kind(cli: CliRunner) -> None:
    result = cli("plugins", "--kind", "simulator")
    assert result.returncode == 0
    assert result.stdout.startswith("simulators:\n")
    assert "mujoco" in result.stdout and "pybullet" in result.stdout
    assert "rxr-bench 0.1.0 (rxr_bench_plugins.simulators)" in result.stdout


@pytest.mark.parametrize(
    ("flag", "bad", "expected"),
    [
        ("--method", "rxr_ipd", "unknown method 'rxr_ipd'; did you mean 'rxr_ipt'?"),
        ("--task", "giat", "unknown task 'giat'; did you mean 'gait'?"),
        ("--object", "cubee", "unknown object 'cubee'; did you mean 'cube'?"),
        ("--simulator", "mojuco", "unknown simulator 'mojuco'; did you mean 'mujoco'?"),
    ],
)
def test_unknown_names_exit_2_with_did_you_mean(
    cli: CliRunner, flag: str, bad: str, expected: str
) -> None:
    args = {"--method": "rxr", "--task": "gait", "--object": "cube", "--simulator": "mujoco"}
    args[flag] = bad
    result = cli("run", *[part for pair in args.items() for part in pair])
    assert result.returncode == 2
    assert expected in result.stderr
    assert "valid:" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize(
    "args",
    [
        ("run", "--method", "rxr"),
        ("run", "--method", "rxr", "--task", "gait", "--object", "cube", "--seed", "x"),
        ("nosuchcommand",),
        (),
    ],
)
def test_usage_errors_are_one_line_and_exit_2(cli: CliRunner, args: tuple[str, ...]) -> None:
    result = cli(*args)
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "error:" in result.stderr


def test_negative_seed_is_a_usage_error(cli: CliRunner) -> None:
    result = cli("run", "--method", "rxr", "--task", "gait", "--object", "U", "--seed", "-1")
    assert result.returncode == 2
    assert "seed must be a non-negative integer" in result.stderr


def test_run_dry_run_prints_the_resolved_plan(cli: CliRunner) -> None:
    result = cli(
        "run", "--method", "fi_ipt", "--task", "g2r", "--object", "L", "--dry-run", "--json"
    )
    assert result.returncode == 0, result.stderr
    plan = json.loads(result.stdout)
    components = plan["components"]
    assert components["reset_source"]["name"] == "fi"
    assert components["pretraining"]["name"] == "ipt"
    assert components["simulator"]["name"] == "mujoco"
    assert plan["request"]["seed"] == 0
    assert plan["suite_version"]


@pytest.mark.parametrize("command", ["plugins", "run"])
def test_help_documents_every_option(cli: CliRunner, command: str) -> None:
    result = cli(command, "--help")
    assert result.returncode == 0
    from rxr_bench.cli import build_parser

    subparsers = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    for action in subparsers[command]._actions:
        for option in action.option_strings:
            assert option in result.stdout
        if action.option_strings and action.help is not None:
            assert action.help.split("(")[0].strip()[:20] in " ".join(result.stdout.split())

"""The command line, through the installed console script."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.conftest import PACKAGES, SCRIPTS, CliRunner, pip_install_target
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
    cli_inline: CliRunner, flag: str, bad: str, expected: str
) -> None:
    cli = cli_inline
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


def test_negative_seed_is_a_usage_error(cli_inline: CliRunner) -> None:
    result = cli_inline("run", "--method", "rxr", "--task", "gait", "--object", "U", "--seed", "-1")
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


RUN = ("run", "--method", "fi", "--task", "gait", "--object", "cube")
SWEEP = ("sweep", "--methods", "fi", "--tasks", "gait", "--objects", "cube")
BAD_INPUTS = {
    "--threads 0": (
        (*RUN, "--threads", "0"), 2, "rxr-bench run: error: --threads must be at least 1, got 0"
    ),
    "tree --nodes 0": (
        ("tree", "--object", "cube", "--nodes", "0"), 2,
        "rxr-bench tree: error: --nodes, --reset-nodes, --kmax and --batch must be at least 1",
    ),
    "a negative --alpha": (
        ("tree", "--object", "cube", "--alpha", "-1"), 2, "and --alpha positive",
    ),
    "an --alpha that is no number": (
        ("tree", "--object", "cube", "--alpha", "abc"), 2,
        "argument --alpha: invalid float value: 'abc'",
    ),
    "run --record x.json": (
        (*RUN, "--record", "x.json"), 2,
        "rxr-bench run: error: --record needs a .mcap file name, got x.json",
    ),
    "--set without =": (
        (*RUN, "--set", "train_steps"), 2, "budget override 'train_steps' must be KEY=VALUE",
    ),
    "sweep --workers 0": (
        (*SWEEP, "--workers", "0"), 2,
        "rxr-bench sweep: error: --workers must be at least 1, got 0",
    ),
    "sweep --retries -1": (
        (*SWEEP, "--retries", "-1"), 2,
        "rxr-bench sweep: error: --retries must be at least 0, got -1",
    ),
}  # fmt: skip


def _one_line_error(result: subprocess.CompletedProcess[str]) -> str:
    assert "Traceback" not in result.stderr, result.stderr
    errors = [line for line in result.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1, result.stderr
    return errors[0]


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_each_bad_input_is_one_line_with_its_exit_code(
    cli_inline: CliRunner, case: str, tmp_path: Path
) -> None:
    cli = cli_inline
    args, code, message = BAD_INPUTS[case]
    result = cli(*args, "--out", str(tmp_path / "out")) if args[0] == "sweep" else cli(*args)
    assert result.returncode == code, result.stderr
    assert message in _one_line_error(result)
    assert not (tmp_path / "out" / "sweep.json").exists()  # refused before anything ran


@pytest.fixture(scope="module")
def hold_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished run directory (the hold reference on the smoke budget: seconds)."""
    root = tmp_path_factory.mktemp("hold-run")
    out = root / "run"
    result = subprocess.run(
        [str(SCRIPTS / "rxr-bench"), "run", "--method", "hold", "--task", "gait", "--object",
         "cube", "--budget", "smoke", "--out", str(out), "--no-progress"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return out


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (("--write", "--target", "sim"), "--write and --record apply to simulation evaluation"),
        (("--target", "sim", "--trial-seconds", "0"), "--trial-seconds must be positive, got 0"),
        (("--target", "sim", "--trials", "0"), "--trials must be at least 1, got 0"),
    ],
)
def test_evaluate_refuses_bad_target_options(
    cli_inline: CliRunner, hold_run: Path, extra: tuple[str, ...], message: str
) -> None:
    before = sorted(p.name for p in hold_run.rglob("*"))
    result = cli_inline("evaluate", str(hold_run), *extra)
    assert result.returncode == 2 and message in _one_line_error(result)
    assert sorted(p.name for p in hold_run.rglob("*")) == before  # nothing written


def test_resume_with_other_flags_names_them(cli_inline: CliRunner, hold_run: Path) -> None:
    result = cli_inline("run", "--resume", str(hold_run), "--seed", "0", "--budget", "small")
    assert result.returncode == 2
    assert "--resume takes the run's own configuration; drop --budget, --seed" in _one_line_error(
        result
    )


def test_engine_ray_without_ray_says_how_to_install_it(cli: CliRunner, tmp_path: Path) -> None:
    no_ray = tmp_path / "no-ray"
    (no_ray / "ray").mkdir(parents=True)
    (no_ray / "ray" / "__init__.py").write_text("raise ImportError('No module named ray')\n")
    result = cli(*SWEEP, "--engine", "ray", "--out", str(tmp_path / "out"), sites=(no_ray,))
    assert result.returncode == 2
    assert "--engine ray needs Ray: pip install 'rxr-bench[ray]'" in _one_line_error(result)
    assert not (tmp_path / "out" / "sweep.json").exists()


@pytest.fixture(scope="module")
def heavy_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return pip_install_target(PACKAGES / "heavy_object", tmp_path_factory.mktemp("heavy"))


def test_check_sim_exits_1_when_a_check_fails(cli: CliRunner, heavy_site: Path) -> None:
    passing = cli("check-sim", "--object", "cube")
    assert passing.returncode == 0, passing.stdout + passing.stderr
    assert "FAIL" not in passing.stdout
    failing = cli("check-sim", "--object", "lead_cube", sites=(heavy_site,))
    assert failing.returncode == 1, failing.stdout + failing.stderr
    assert "  FAIL  grasp_holds" in failing.stdout and "PASS  kinematics" in failing.stdout


def test_every_option_of_every_command_is_documented() -> None:
    """The README or docs/ names every option of every command (help text alone is not
    documentation a user finds before installing)."""
    from rxr_bench.cli import build_parser

    root = Path(__file__).resolve().parent.parent
    text = (root / "README.md").read_text() + "".join(
        p.read_text() for p in sorted((root / "docs").glob("*.md"))
    )
    subparsers = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    undocumented = [
        f"{command} {option}"
        for command, parser in subparsers.items()
        for action in parser._actions
        for option in action.option_strings
        if option.startswith("--") and option != "--help" and option not in text
    ]
    assert not undocumented, f"options missing from README.md and docs/: {undocumented}"


def test_a_run_of_another_task_version_is_refused_not_misread(
    cli_inline: CliRunner, smoke_run: Path, tmp_path: Path
) -> None:
    """A run trained on an older gait (another observation) is refused by evaluate and by
    --resume with a one-line error naming both versions, and nothing in it changes."""
    old = tmp_path / "old-run"
    shutil.copytree(smoke_run, old)
    config = json.loads((old / "config.json").read_text())
    config["components"]["task"]["version"] = "3"
    (old / "config.json").write_text(json.dumps(config))
    before = {p.name: p.read_bytes() for p in old.rglob("*") if p.is_file()}
    evaluated = cli_inline("evaluate", str(old))
    assert evaluated.returncode == 2
    assert "was trained on task gait v3; this code defines gait v4" in _one_line_error(evaluated)
    resumed = cli_inline("run", "--resume", str(old))
    assert resumed.returncode == 2 and "gait v3" in _one_line_error(resumed)
    config["components"]["task"]["version"] = "4"
    config["suite_version"] = "0.2"
    (old / "config.json").write_text(json.dumps(config))
    resumed = cli_inline("run", "--resume", str(old))
    assert resumed.returncode == 2 and "made by suite v0.2" in _one_line_error(resumed)
    after = {p.name: p.read_bytes() for p in old.rglob("*") if p.is_file()}
    assert after.keys() == before.keys() and after["status.json"] == before["status.json"]


@pytest.mark.parametrize(
    ("method", "unused", "taken"),
    [
        ("rxr", "sgs_roll_noise=0.6", "reset source 'rxr_tree' takes few_tips_share, grasp_share"),
        ("sgs", "grasp_share=0.5", "reset source 'sgs' takes sgs_pool, sgs_roll_noise"),
        ("fi", "grasp_share=0.5, sgs_roll_noise=0.6", "reset source 'fi' takes no budget field"),
    ],
)
def test_a_reset_field_the_source_does_not_take_is_named_in_one_warning_line(
    cli_inline: CliRunner, method: str, unused: str, taken: str
) -> None:
    result = cli_inline(
        *("run", "--method", method, "--task", "gait", "--object", "cube", "--dry-run"),
        *("--set", "sgs_roll_noise=0.6", "--set", "grasp_share=0.5"),
    )
    assert result.returncode == 0, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert f"warning: --set {unused} changes nothing in this run" in lines[0]
    assert taken in lines[0]


def test_reset_fields_every_source_takes_or_the_named_budget_give_no_warning(
    cli_inline: CliRunner,
) -> None:
    for method, extra in (
        ("rxr", ("--set", "grasp_share=0.5", "--set", "tree_nodes=500")),
        ("rxr", ()),
        ("hold", ("--set", "grasp_share=0.5")),  # a reference policy: no reset source
    ):
        result = cli_inline(
            *("run", "--method", method, "--task", "gait", "--object", "cube", "--dry-run"),
            *extra,
        )
        assert result.returncode == 0, result.stderr
        assert "warning" not in result.stderr, result.stderr

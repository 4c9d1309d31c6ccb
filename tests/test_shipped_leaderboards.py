"""The committed leaderboard tables are exactly what their stated command makes from their
stored runs (leaderboards/tables.json lists each table and its command)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rxr_bench.cli import main

ROOT = Path(__file__).resolve().parent.parent
MANIFEST = json.loads((ROOT / "leaderboards" / "tables.json").read_text())


def _words(script: Path) -> str:
    """A shell script's text with its line continuations joined and its spacing single."""
    return " ".join(script.read_text().replace("\\\n", " ").split())


def test_the_manifest_lists_tables_and_the_script_makes_them() -> None:
    """Each table names the sweep that made its runs, the command that makes it and the
    script that reproduces it; the script runs exactly those."""
    assert MANIFEST
    targets_script = _words(ROOT / "leaderboards" / "evaluate-targets.sh")
    assert 'evaluate "$1" --target "$2"' in targets_script
    for entry in MANIFEST:
        assert (ROOT / entry["file"]).is_file(), entry["file"]
        script = _words(ROOT / entry["script"])
        assert entry["command"][-2:] == ["--out", entry["file"]]
        runs = entry["command"][1]
        assert entry["sweep"][-2:] == ["--out", runs] and (ROOT / runs).is_dir()
        assert " ".join(["sweep", *entry["sweep"][1:-2], "--out", '"$RUNS"']) in script
        assert " ".join(["leaderboard", '"$RUNS"', *entry["command"][2:]]) in script
        assert f"RUNS={runs}" in script or f"RUNS=${{RUNS:-{runs}}}" in script
        summary = json.loads((ROOT / runs / "sweep.json").read_text())
        assert summary["cells"] == len(summary["finished"])
        # "skipped": complete before the sweep's last invocation (the scripts may be rerun)
        assert {c["status"] for c in summary["finished"]} <= {"complete", "skipped"}
        # every run complete, and evaluated on each listed hardware target by the script's loop
        call = " ".join(["bash leaderboards/evaluate-targets.sh", '"$RUNS"', *entry["targets"]])
        assert call in script
        for cell in summary["finished"]:
            run = ROOT / runs / Path(cell["directory"]).name
            status = json.loads((run / "status.json").read_text())
            assert status["status"] == "complete", cell["directory"]
            for target in entry["targets"]:
                record = json.loads((run / "targets" / f"{target}-revolutions.json").read_text())
                assert record["complete"] and not record["git_commit"].endswith("+dirty")


@pytest.mark.parametrize("entry", MANIFEST, ids=[e["file"] for e in MANIFEST])
def test_a_shipped_table_is_regenerated_bit_for_bit(
    entry: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(ROOT)
    out = tmp_path / Path(entry["file"]).name
    assert main([*entry["command"][:-1], str(out)]) == 0
    assert out.read_bytes() == (ROOT / entry["file"]).read_bytes()


@pytest.mark.parametrize(
    "entry",
    [e for e in MANIFEST if e["file"].endswith(".json")],
    ids=[e["file"] for e in MANIFEST if e["file"].endswith(".json")],
)
def test_a_tables_own_runs_compare_unchanged_against_it(
    entry: dict, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """`rxr-bench compare` of a table's own runs against it finds no change in any cell
    (cells of equal seed scores once read as regressions through a last-bit difference
    between their IQM and their interval)."""
    monkeypatch.chdir(ROOT)
    assert main(["compare", entry["command"][1], "--baseline", entry["file"]]) == 0
    summary = capsys.readouterr().out.strip().splitlines()[-1]
    assert summary.endswith(": 0 regressions, 0 improvements."), summary

"""``vahead simulate``: writes the log and its truth, one-line errors with exit status 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from _helpers import exit_status

SHORT_TOML = 'base = "short"\nduration_s = 30\n[traffic]\ncut_ins = 0\n'


def test_simulate_writes_log_and_truth(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT_TOML)
    out = tmp_path / "new" / "deeper" / "drive.mcap"
    assert (
        exit_status(["simulate", "--scenario", str(scenario), "--seed", "4", "--out", str(out)])
        == 0
    )
    printed = capsys.readouterr().out
    assert out.exists() and out.read_bytes()[:5] == b"\x89MCAP"
    truth_json = tmp_path / "new" / "deeper" / "drive.truth.json"
    truth_csv = tmp_path / "new" / "deeper" / "drive.truth.csv"
    assert truth_csv.exists()
    truth = json.loads(truth_json.read_text())
    assert truth["seed"] == 4 and list(truth["targets"]) == ["17"]
    assert str(out) in printed and str(truth_json) in printed and "30 s" in printed
    assert "1 target segments" in printed


def test_simulate_format_option_and_folder(tmp_path: Path) -> None:
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT_TOML)
    out = tmp_path / "bag"
    args = ["simulate", "--scenario", str(scenario), "--format", "ros2-mcap", "--out", str(out)]
    assert exit_status(args) == 0
    assert (out / "metadata.yaml").exists() and (out / "bag.mcap").exists()
    assert (tmp_path / "bag.truth.json").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scenario", "nope"], "unknown scenario 'nope'"),
        (["--scenario", "missing.toml"], "missing.toml: scenario file not found"),
        (["--scenario", "short", "--out-suffix"], "No such option '--out-suffix'"),
        (["--scenario", "short", "--seed", "-1"], "'--seed': -1 is not in the range x>=0"),
    ],
)
def test_bad_scenario_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    out = tmp_path / "x.mcap"
    code = exit_status(["simulate", *args, "--out", str(out)])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(("vahead: error:", "vahead simulate: error:")) and message in err
    assert len(err.splitlines()) == 1
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_an_empty_out_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert exit_status(["simulate", "--scenario", "short", "--out", ""]) == 2
    err = capsys.readouterr().err.strip()
    assert "'--out': empty path" in err and len(err.splitlines()) == 1


def test_unknown_suffix_fails_before_simulating(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = exit_status(["simulate", "--scenario", "thesis", "--out", str(tmp_path / "x.parquet")])
    assert code == 2
    assert "cannot tell the format from the suffix '.parquet'" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []

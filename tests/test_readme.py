"""The README's front door: its set-up commands and the sample output it shows.

The sample output in the README is checked line by line against what ``vahead analyze``
prints on the bundled drive, so the front page cannot go stale when the method changes.
"""

from __future__ import annotations

import re
from pathlib import Path

from click.testing import CliRunner

from vahead_cli.cli.main import cli

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MARKER = "<!-- sample-output: vahead analyze -->"


def readme_block(marker: str) -> list[str]:
    """The lines of the fenced block right after ``marker`` in the README."""
    text = README.read_text(encoding="utf-8")
    after = text[text.index(marker) + len(marker) :]
    match = re.match(r"\s*```[^\n]*\n(.*?)\n```", after, re.DOTALL)
    assert match is not None, f"no fenced block after {marker} in README.md"
    return [line for line in match.group(1).splitlines() if line.strip()]


def test_readme_sample_output_is_what_analyze_prints(tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["analyze", "--no-report", "--out", str(tmp_path / "run")])
    assert result.exit_code == 0, result.output
    printed = result.output.splitlines()
    shown = readme_block(MARKER)
    # The first line names the bundled file by its installed path; the README shows it
    # relative to the checkout.
    assert printed[0].endswith(shown[0].removeprefix("analysed ")), (printed[0], shown[0])
    missing = [line for line in shown[1:] if line not in printed]
    assert not missing, "README sample output is stale; vahead analyze prints:\n" + "\n".join(
        printed[: len(shown) + 2]
    )


def test_ci_runs_the_readme_test_command() -> None:
    readme = README.read_text(encoding="utf-8")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    for command in ("pip install . && vahead analyze", "pip install '.[all]' && python -m pytest"):
        assert command in readme
    assert "pip install '.[all]' && python -m pytest" in ci

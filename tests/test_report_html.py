"""report.html answers first: one card per heavy target, then errors, figures, folded inputs;
checked in headless Chromium as a reader sees it (issue 20)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from test_report import NA, default_truth, edit_results, write_run
from test_report_figures import _with_intervals
from vahead_cli.report import render_run

CHROMIUM = Path("/usr/bin/chromium")
#: scripts/report_images.py holds the Chromium command line the docs' screenshots use.
SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"

#: Written into a copy of the page (the page itself has no script): on load it records every
#: card's box, the broken images and the page's scroll width in a <pre id="probe">, which
#: ``--dump-dom`` then prints.
PROBE = """<script>
window.addEventListener("load", () => {
  const cards = [...document.querySelectorAll(".card")].map((c) => {
    const b = c.getBoundingClientRect();
    return {id: c.id, top: b.top, bottom: b.bottom, left: b.left, right: b.right};
  });
  const broken = [...document.images].filter((i) => !(i.complete && i.naturalWidth > 0));
  const probe = document.createElement("pre");
  probe.id = "probe";
  probe.textContent = JSON.stringify({
    cards, broken: broken.length, images: document.images.length,
    width: window.innerWidth, height: window.innerHeight,
    scrollWidth: document.documentElement.scrollWidth,
  });
  document.body.appendChild(probe);
});
</script>"""


def _text(run_dir: Path) -> str:
    return (run_dir / "report.html").read_text(encoding="utf-8")


def _card(text: str, tid: str) -> str:
    match = re.search(rf'<article class="[^"]*" id="card-{tid}">(.*?)</article>', text)
    assert match, f"no card for target {tid}"
    return re.sub(r"<[^>]+>", " ", match.group(1))


@pytest.fixture(scope="module")
def trust_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run_dir = write_run(tmp_path_factory.mktemp("html") / "run", truth=default_truth())
    edit_results(run_dir, _with_intervals)
    render_run(run_dir)
    return run_dir


@pytest.fixture(scope="module")
def plain_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run_dir = write_run(tmp_path_factory.mktemp("plain") / "run")
    render_run(run_dir)
    return run_dir


def test_the_page_answers_first(trust_run: Path) -> None:
    text = _text(trust_run)
    order = [
        text.index('id="card-17"'),
        text.index('id="card-23"'),
        text.index("<h2>Errors against truth</h2>"),
        text.index('<figure id="fig-mass_power"'),
        text.index('<figure id="fig-target_17"'),
        text.index("<details><summary>Inputs</summary>"),
        text.index("<details><summary>Parameters</summary>"),
    ]
    assert order == sorted(order)
    # Inputs and parameters only inside <details>.
    params = text.index("front_area_m2")
    assert text.rindex("<details>", 0, params) > text.rindex("</details>", 0, params)


def test_cards_show_intervals_trusted_from_and_warnings(trust_run: Path) -> None:
    card = _card(_text(trust_run), "17")
    assert "20.0 t" in card and "90 %: 5.0–90.0" in card and "50 %: 19.0–21.0" in card
    assert "310 kW" in card and "90 %: 100–1200" in card
    assert "3.10 %" in card and "90 %: -5.00–40.00" in card and "measured 2.60" in card
    assert "65 s" in card  # trusted from: segment start 5 s + 60 s
    assert "prior_dominated: power rests on the prior" in card
    assert "21.1 t" in card and "3.40 %" in card  # the truth, when known


def test_cards_without_the_trust_fields_show_dashes(plain_run: Path) -> None:
    text = _text(plain_run)
    card = _card(text, "23")
    assert "44.0 t" in card and re.search(rf"90 %: {NA}\s+·\s+50 %: {NA}", card)
    assert re.search(rf"trusted from\s+{NA}", card)
    assert re.search(rf"max power\s+{NA}\s+90", card)  # no power: a dash, no unit, not 0
    assert "no full-power interval found: power unknown for target 23" in card
    # A warning naming no target stays under the cards.
    assert "radar dropped out for 3.2 s at t = 100 s" in text.split("</section>", 1)[1]


def test_the_truth_file_is_named(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run", truth=default_truth())

    def name_it(doc: dict[str, Any]) -> None:
        doc["truth_file"] = "drive.truth.json"

    edit_results(run_dir, name_it)
    render_run(run_dir)
    assert "Truth: drive.truth.json." in _text(run_dir)


def test_not_heavy_targets_are_one_line(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run")

    def make_23_a_car(doc: dict[str, Any]) -> None:
        doc["targets"][1].update(vehicle_class="car", estimated=False)

    edit_results(run_dir, make_23_a_car)
    render_run(run_dir)
    text = _text(run_dir)
    assert 'id="card-23"' not in text
    assert "Not estimated (not heavy): 23 (car, 360–595 s)." in text


def _chromium() -> str:
    binary = shutil.which("chromium") or (str(CHROMIUM) if CHROMIUM.exists() else None)
    if binary is None:
        pytest.skip("chromium not installed (apt-get install chromium)")
    return binary


def _probe(page: Path, tmp_path: Path, width: int, height: int) -> dict[str, Any]:
    """Load a copy of ``page`` with :data:`PROBE` in Chromium at width × height [px]."""
    probed = tmp_path / "probed.html"
    probed.write_text(page.read_text(encoding="utf-8").replace("</body>", PROBE + "</body>"))
    if str(SCRIPTS) not in sys.path:
        sys.path.insert(0, str(SCRIPTS))
    from report_images import chromium_command

    cmd = chromium_command(
        _chromium(),
        tmp_path / "profile",
        (width, height),
        "--virtual-time-budget=20000",
        "--dump-dom",
        probed.resolve().as_uri(),
    )
    env = {**os.environ, "HOME": str(tmp_path)}
    proc = subprocess.run(cmd, capture_output=True, timeout=180, env=env, check=False)
    assert proc.returncode == 0, proc.stderr.decode(errors="replace")[-2000:]
    match = re.search(r'<pre id="probe">(.*?)</pre>', proc.stdout.decode())
    assert match, "the probe did not run"
    probe: dict[str, Any] = json.loads(match.group(1).replace("&quot;", '"'))
    return probe


def test_the_first_screen_holds_every_card_and_no_image_is_broken(
    trust_run: Path, tmp_path: Path
) -> None:
    probe = _probe(trust_run / "report.html", tmp_path, 1280, 800)
    assert probe["width"] == 1280
    assert probe["images"] >= 5 and probe["broken"] == 0
    assert [c["id"] for c in probe["cards"]] == ["card-17", "card-23"]
    for card in probe["cards"]:
        assert card["top"] >= 0 and card["bottom"] <= 800 and card["right"] <= 1280, card
    assert probe["scrollWidth"] <= 1280


def test_on_a_phone_the_cards_stack_and_nothing_scrolls_sideways(
    trust_run: Path, tmp_path: Path
) -> None:
    probe = _probe(trust_run / "report.html", tmp_path, 390, 844)
    width = probe["width"]  # headless Chromium keeps a window at least 500 px wide
    assert width <= 500
    first, second = probe["cards"]
    assert second["top"] >= first["bottom"]  # one column
    assert first["right"] <= width and probe["scrollWidth"] <= width

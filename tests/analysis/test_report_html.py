"""report.html of real output folders, opened in headless Chromium through Selenium: every
image loads and every table has rows."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pgmarl_sumo.analysis.html import markdown_html, write_report

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")


def test_markdown_html_renders_the_report_subset() -> None:
    text = ("# Title\n\nA `code` and **bold** line\ncontinued.\n\n- one\n- two <b>\n\n"
            "| a | n |\n| --- | ---: |\n| x\\|y | 3 |\n\n| empty |\n| --- |")
    out = markdown_html(text)
    assert "<h2>Title</h2>" in out
    assert "<p>A <code>code</code> and <strong>bold</strong> line continued.</p>" in out
    assert "<li>two &lt;b&gt;</li>" in out
    assert "<td>x|y</td><td class=num>3</td>" in out
    assert out.count("<table>") == 1  # the table without rows is left out


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    webdriver = pytest.importorskip("selenium.webdriver")
    if not (CHROMIUM.is_file() and CHROMEDRIVER.is_file()):
        pytest.skip("Debian's chromium and chromium-driver are not installed")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--window-size=1200,900",
                 f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    yield driver
    driver.quit()


def _check_page(driver, report: Path) -> dict:
    driver.get(report.resolve().as_uri())
    images = driver.execute_script(
        "return Array.from(document.images, i => [i.alt, i.complete, i.naturalWidth]);")
    tables = driver.execute_script(
        "return Array.from(document.querySelectorAll('table'),"
        " t => t.querySelectorAll('tbody tr').length);")
    assert images and all(complete and width > 0 for _, complete, width in images), images
    assert tables and all(rows > 0 for rows in tables), tables
    return {"title": driver.title, "images": [alt for alt, _, _ in images], "tables": tables}


@pytest.fixture(scope="module")
def paper_folder(tmp_path_factory) -> Path:
    from pgmarl_sumo.core.qtable import QConfig
    from pgmarl_sumo.runs.paper import PaperConfig, run_paper

    report = run_paper(PaperConfig(tests=3, q=QConfig(episodes=60)), progress=False)
    return report.save(tmp_path_factory.mktemp("report") / "paper")


def test_paper_report_opens_in_chromium(browser, paper_folder) -> None:
    out = paper_folder
    page = _check_page(browser, out / "report.html")
    assert page["title"] == "PG-MARL grid experiment"
    assert {"fig2 training steps", "fig6 collisions"} <= set(page["images"])
    assert len(page["images"]) == len(list(out.glob("*.png")))


def test_report_is_self_contained(paper_folder, tmp_path) -> None:
    out = paper_folder
    moved = tmp_path / "elsewhere.html"
    shutil.copy(out / "report.html", moved)
    text = moved.read_text()
    assert text.count("data:image/png;base64,") == len(list(out.glob("*.png")))
    assert 'src="http' not in text and "<link" not in text
    assert "Configuration (<code>manifest.json</code>)" in text
    (out / "report.html").unlink()
    assert write_report(out).read_text() == text  # rebuilt from the folder's files alone


@pytest.mark.slow
def test_sumo_report_with_replay_opens_in_chromium(browser, tmp_path) -> None:
    from pgmarl_sumo.cli.main import main

    out = tmp_path / "run"
    assert main(["run", "--episodes", "1", "--strategies", "hungarian-bfs-replan,greedy",
                 "--horizon", "300", "--out", str(out), "--quiet"]) == 0
    assert main(["replay", str(out), "--strategy", "greedy", "--episode", "0"]) == 0
    page = _check_page(browser, out / "report.html")
    assert "replay greedy 0" in page["images"]
    assert {"map", "closures", "routes greedy"} <= set(page["images"])

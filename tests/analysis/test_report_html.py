"""report.html of real output folders, opened in headless Chromium through Selenium at 1,280 px:
nothing overflows sideways, every image loads, every table has rows, and a run's verdict fits the
first screen."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pgmarl_sumo.analysis.html import markdown_html, write_report

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
WIDTH, HEIGHT = 1280, 800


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
                 "--disable-sync", f"--window-size={WIDTH},{HEIGHT}",
                 f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    yield driver
    driver.quit()


def _problems(driver, page: Path) -> list[str]:
    """What is wrong with ``page`` as Chromium shows it: sideways overflow, images missing or broken."""
    driver.get(page.resolve().as_uri())
    found = []
    wide, view = driver.execute_script(
        "return [document.documentElement.scrollWidth, document.documentElement.clientWidth];")
    if wide > view:
        found.append(f"overflows sideways: {wide} px in {view} px")
    images = driver.execute_script(
        "return Array.from(document.images, i => [i.alt, i.complete, i.naturalWidth]);")
    found += [f"image {alt!r} missing or broken" for alt, complete, width in images
              if not (complete and width > 0)]
    return found


def _check_page(driver, report: Path) -> dict:
    assert _problems(driver, report) == []
    images = driver.execute_script("return Array.from(document.images, i => i.alt);")
    tables = driver.execute_script(
        "return Array.from(document.querySelectorAll('table'),"
        " t => t.querySelectorAll('tbody tr').length);")
    assert images and tables and all(rows > 0 for rows in tables), tables
    return {"title": driver.title, "images": images, "tables": tables}


def test_the_checks_catch_overflow_and_a_broken_image(browser, tmp_path) -> None:
    page = tmp_path / "bad.html"
    page.write_text('<html><body><div style="width: 2000px">wide</div>'
                    '<img alt="gone" src="missing.png"><img alt="broken" src="data:image/png;base64,AAAA">'
                    "</body></html>")
    problems = _problems(browser, page)
    assert problems[0].startswith("overflows sideways: 20") and problems[0].endswith(f" in {WIDTH} px")
    assert problems[1:] == ["image 'gone' missing or broken", "image 'broken' missing or broken"]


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
def test_sumo_report_opens_verdict_first_and_its_replay_beside_it(browser, tmp_path) -> None:
    from pgmarl_sumo.cli.main import main

    out = tmp_path / "run"
    assert main(["run", "--episodes", "5", "--strategies", "hungarian-bfs-replan,nexthop,greedy",
                 "--horizon", "300", "--out", str(out), "--quiet", "--workers", "2"]) == 0
    report = (out / "report.html").read_bytes()
    assert main(["replay", str(out), "--strategy", "greedy", "--episode", "0"]) == 0
    assert (out / "report.html").read_bytes() == report  # the run's page is never rewritten
    page = _check_page(browser, out / "report.html")
    assert {"map", "closures", "routes greedy", "boxes"} <= set(page["images"])
    first = browser.execute_script(
        "const t = document.querySelector('.verdict table'), box = t.getBoundingClientRect();"
        "return [box.bottom, window.innerHeight, t.parentElement.scrollWidth, t.parentElement.clientWidth,"
        " document.querySelectorAll('.verdict li').length, document.querySelector('details').open];")
    bottom, height, wide, view, sentences, open_ = first
    assert bottom <= height and wide <= view  # the compact table fits the first screen, no scroll
    assert sentences == 3 and not open_  # a sentence per reference, the failures; the rest folded
    assert _problems(browser, out / "replays.html") == []
    assert browser.execute_script("return Array.from(document.images, i => i.alt);") == ["replay greedy 0"]

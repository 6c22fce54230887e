"""The console in a real browser: Debian's Chromium driven by Selenium through chromedriver,
against a real `skilang serve` process over a folder with a task, and a real learner, watch
run and export. Skips with the reason where Chromium or its driver is missing.

The screenshots of docs/console.md are taken here: set SKILANG_CONSOLE_SHOTS=docs/console to
write them there (by default they go to a temporary folder).
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers import ROOT, peg_without_requirement, skilang, start_console

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(CHROMIUM is None, reason="no Chromium (Debian: apt install chromium)"),
    pytest.mark.skipif(
        DRIVER is None, reason="no chromedriver (Debian: apt install chromium-driver)"
    ),
]
webdriver = pytest.importorskip("selenium.webdriver")


@pytest.fixture(scope="module")
def shots(tmp_path_factory: pytest.TempPathFactory) -> Path:
    where = os.environ.get("SKILANG_CONSOLE_SHOTS")
    folder = (ROOT / where) if where else tmp_path_factory.mktemp("shots")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("served")
    (folder / "tasks").mkdir()
    peg_without_requirement(folder / "tasks")
    (folder / "tasks" / "bad.sk").write_text(
        (ROOT / "tasks" / "peg_in_hole.sk").read_text().replace("radius 5 mm", "radius 5 kg")
    )
    return folder


@pytest.fixture(scope="module")
def url(served: Path) -> Iterator[str]:
    server, base = start_console(served)
    yield base
    server.terminate()
    server.wait(10)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    flags = ["--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1500,1000"]
    for flag in flags:
        options.add_argument(flag)
    options.binary_location = CHROMIUM  # type: ignore[assignment]
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    driver.set_script_timeout(60)
    yield driver
    driver.quit()


def wait_for(driver: Any, script: str, timeout: float = 60.0) -> Any:
    """Polls a JavaScript expression until it is truthy; returns its value."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = driver.execute_script(f"return ({script});")
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {script}")


def shot(driver: Any, folder: Path, name: str) -> None:
    time.sleep(0.4)  # plots finish their transitions
    driver.save_screenshot(str(folder / f"{name}.png"))


def test_a_task_shows_its_plan_tree_scenario_and_diagnostics(
    browser: Any, url: str, shots: Path
) -> None:
    browser.get(url + "#/task/tasks/peg.sk")
    wait_for(browser, "document.querySelector('#tree')")
    plan = browser.execute_script(
        "return [...document.querySelectorAll('#plan li')].map(e => e.textContent)"
    )
    assert plan == ["go_to_linear(arm, home, above_box)", "peg_insertion(arm, peg, box, above_box)"]
    skills = browser.execute_script(
        "return document.querySelectorAll('#tree .node.run_skill').length"
    )
    assert skills == 2
    table = browser.find_element("id", "parameters").text
    assert "peg_insertion.radius" in table and "mm" in table
    shot(browser, shots, "task")
    browser.get(url + "#/task/tasks/bad.sk")
    code = wait_for(browser, "document.querySelector('#diagnostics pre.diag')?.dataset.code")
    assert code.startswith("E")
    assert wait_for(browser, "document.querySelector('#source .line.error')")
    shot(browser, shots, "diagnostics")


@pytest.fixture(scope="module")
def learned(browser: Any, url: str, shots: Path) -> str:
    """A tiny learning run started from the task page's form; returns its path."""
    browser.get(url + "#/task/tasks/peg.sk")
    wait_for(browser, "document.querySelector('#learn-form')")
    browser.execute_script("window.__sameDocument = true;")
    for name, value in {
        "evaluations": "6",
        "worlds": "1",
        "episode": "1.5",
        "workers": "1",
    }.items():
        field = browser.find_element("css selector", f"#learn-form [name={name}]")
        field.clear()
        field.send_keys(value)
    browser.find_element(
        "css selector", "#learn-form [name=optimizer] option[value=random]"
    ).click()
    browser.find_element("id", "learn-start").click()
    path = wait_for(browser, "location.hash.startsWith('#/run/') && location.hash.slice(6)", 90)
    return str(path)


def test_learning_progress_updates_without_a_reload(
    browser: Any, learned: str, shots: Path
) -> None:
    first = wait_for(browser, "document.querySelector('#recorded')?.textContent")
    assert first.endswith("/ 6")
    wait_for(browser, "document.querySelector('#recorded')?.textContent === '6 / 6'", 240)
    wait_for(browser, "document.querySelector('#run-state')?.textContent === 'done'", 60)
    assert browser.execute_script("return window.__sameDocument === true")  # never reloaded
    shot(browser, shots, "progress")


def _click_front_point(browser: Any, url: str, learned: str) -> None:
    from selenium.webdriver.common.action_chains import ActionChains

    browser.get(url + f"#/run/{learned}::front")
    wait_for(browser, "document.querySelector('#front-plot')?.dataset.ready > 0")
    point = browser.find_elements(
        "css selector", "#front-plot .scatterlayer .trace:last-child .point"
    )
    assert point, "the front has no point"
    ActionChains(browser).move_to_element(point[0]).click().perform()
    wait_for(
        browser, "document.querySelector('#detail-title')?.textContent.startsWith('Evaluation #')"
    )


def test_clicking_a_front_point_shows_its_parameters(
    browser: Any, url: str, learned: str, shots: Path
) -> None:
    _click_front_point(browser, url, learned)
    params = browser.find_element("id", "detail-params").text
    assert "peg_insertion.radius" in params and "mm" in params
    assert browser.find_element("id", "per-start").text.count("/") >= 1
    shot(browser, shots, "front")


def test_a_watch_run_gives_a_playable_video(
    browser: Any, url: str, learned: str, shots: Path
) -> None:
    _click_front_point(browser, url, learned)
    browser.find_element("id", "watch-go").click()
    wait_for(browser, "location.hash.endsWith('::watch')")
    state = wait_for(
        browser,
        "(() => { const v = document.querySelector('video'); return v && v.readyState >= 2 && "
        "v.duration > 0 && v.videoWidth > 0 && [v.readyState, v.duration, v.videoWidth]; })()",
        240,
    )
    assert state[1] > 0.5 and state[2] >= 320
    browser.execute_script(
        "const v = document.querySelector('video'); v.muted = true; v.currentTime = v.duration / 2;"
    )
    wait_for(browser, "document.querySelector('[data-watch] .plot .main-svg')")
    shot(browser, shots, "watch")


def test_an_exported_policy_runs_with_skilang_run(
    browser: Any, url: str, learned: str, served: Path, shots: Path
) -> None:
    _click_front_point(browser, url, learned)
    browser.find_element("id", "export-go").click()
    policy = wait_for(browser, "document.querySelector('#policy-link')?.textContent")
    shot(browser, shots, "export")
    ran = skilang("run", str(served / "tasks" / "peg.sk"), "--policy", str(served / policy),
                  "--episode", "1", "--json", cwd=served)  # fmt: skip
    assert ran.returncode == 0, ran.stderr


def test_a_ticked_solution_is_validated_with_its_interval(
    browser: Any, url: str, learned: str, shots: Path
) -> None:
    _click_front_point(browser, url, learned)
    browser.find_element("id", "pick-validate").click()
    assert "solutions" in browser.find_element("id", "validate-picked").text
    worlds = browser.find_element("id", "validate-worlds")
    worlds.clear()
    worlds.send_keys("2")
    browser.find_element("id", "validate-go").click()
    cells = wait_for(
        browser,
        "[...document.querySelectorAll('.validation-table tr td')].map(e => e.textContent)",
        240,
    )
    assert any("–" in c and "%" in c for c in cells)  # the 95 % interval
    assert browser.find_element("id", "validate-worlds").get_attribute("value") == "2"
    browser.execute_script("document.querySelector('#validation').scrollIntoView()")
    shot(browser, shots, "validation")

"""The console in a real browser: Debian's Chromium driven by Selenium through chromedriver,
against a real `skilang serve` process over a folder with a task, and a real learner, watch
run and export; the attacks a web page can make on it (a hostile page on another port of this
machine, a DNS-rebound name); its token; and the records the project commits, grouped by
folder. Skips with the reason where Chromium or its driver is missing.

The screenshots of docs/console.md are taken here: set SKILANG_CONSOLE_SHOTS=docs/console to
write them there (by default they go to a temporary folder).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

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
#: A name of the attacker's, which the browser resolves to this machine: what DNS rebinding
#: does (Chromium's --host-resolver-rules stands in for the attacker's DNS server).
ATTACKER = "attacker.example"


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
    # with its requirement: learned raced (the default), its budget in episodes
    shutil.copy(ROOT / "tasks" / "peg_in_hole.sk", folder / "tasks" / "raced.sk")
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
    flags = ["--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1500,1000",
             f"--host-resolver-rules=MAP {ATTACKER} 127.0.0.1"]  # fmt: skip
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


def learn_from_the_form(browser: Any, url: str, task: str, fields: dict[str, str]) -> str:
    """Starts random search on `task` from its page's learn form, with `fields` typed in;
    returns the run's path once the page shows it."""
    browser.get(url + f"#/task/{task}")
    wait_for(browser, "document.querySelector('#learn-form')")
    browser.execute_script("window.__sameDocument = true;")
    for name, value in fields.items():
        field = browser.find_element("css selector", f"#learn-form [name={name}]")
        field.clear()
        field.send_keys(value)
    browser.find_element(
        "css selector", "#learn-form [name=optimizer] option[value=random]"
    ).click()
    browser.find_element("id", "learn-start").click()
    path = wait_for(browser, "location.hash.startsWith('#/run/') && location.hash.slice(6)", 90)
    return str(path)


@pytest.fixture(scope="module")
def learned(browser: Any, url: str, shots: Path) -> str:
    """A tiny learning run started from the task page's form; returns its path."""
    fields = {"evaluations": "6", "worlds": "1", "episode": "1.5", "workers": "1"}
    return learn_from_the_form(browser, url, "tasks/peg.sk", fields)


def test_learning_progress_updates_without_a_reload(
    browser: Any, learned: str, shots: Path
) -> None:
    first = wait_for(browser, "document.querySelector('#recorded')?.textContent")
    assert first.endswith("/ 6")
    wait_for(browser, "document.querySelector('#recorded')?.textContent === '6 / 6'", 240)
    wait_for(browser, "document.querySelector('#run-state')?.textContent === 'done'", 60)
    assert browser.execute_script("return window.__sameDocument === true")  # never reloaded
    shot(browser, shots, "progress")


def test_a_raced_run_counts_its_episodes(browser: Any, url: str) -> None:
    """A run with a success requirement is raced by default: its budget (3 evaluations' worth
    of 1 world) is counted in episodes in the progress view and the sidebar, and the resume
    field takes evaluations' worth, as `--evaluations` does."""
    fields = {"evaluations": "3", "worlds": "1", "episode": "1", "workers": "1"}
    path = learn_from_the_form(browser, url, "tasks/raced.sk", fields)
    wait_for(browser, "document.querySelector('#run-state')?.textContent === 'done'", 240)
    stats = wait_for(browser, "document.querySelector('#recorded')?.parentElement.textContent")
    assert stats == "3 / 3episodes", stats
    # the sidebar's list is refreshed on its own schedule: wait for the finished count
    counted = f"document.querySelector('#run-list [data-run=\"{path}\"] small')?.textContent"
    assert wait_for(browser, f"{counted} === '3/3 episodes' && {counted}", 60) == "3/3 episodes"
    label = browser.find_element("css selector", "#run-controls label").text
    assert "evaluations' worth" in label
    assert browser.find_element("id", "resume-evaluations").get_attribute("value") == "3"


def click(browser: Any, element_id: str) -> None:
    """Clicks the element `element_id`, found again if a live update redrew it in between
    (the run's event stream redraws the view when the record's files change)."""
    from selenium.common.exceptions import StaleElementReferenceException

    for _ in range(20):
        try:
            browser.find_element("id", element_id).click()
            return
        except StaleElementReferenceException:
            time.sleep(0.25)
    browser.find_element("id", element_id).click()


def _click_front_point(browser: Any, url: str, learned: str) -> None:
    from selenium.common.exceptions import StaleElementReferenceException
    from selenium.webdriver.common.action_chains import ActionChains

    browser.get(url + f"#/run/{learned}::front")
    wait_for(browser, "document.querySelector('#front-plot')?.dataset.ready > 0")
    # the view redraws the plot when the record's files change (the run's last writes, its
    # plots): a point found just before a redraw is gone when clicked, so find it again
    for _ in range(20):
        point = browser.find_elements(
            "css selector", "#front-plot .scatterlayer .trace:last-child .point"
        )
        assert point, "the front has no point"
        try:
            ActionChains(browser).move_to_element(point[0]).click().perform()
            break
        except StaleElementReferenceException:
            time.sleep(0.25)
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
    click(browser, "watch-go")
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
    click(browser, "export-go")
    policy = wait_for(browser, "document.querySelector('#policy-link')?.textContent")
    shot(browser, shots, "export")
    ran = skilang("run", str(served / "tasks" / "peg.sk"), "--policy", str(served / policy),
                  "--episode", "1", "--json", cwd=served)  # fmt: skip
    assert ran.returncode == 0, ran.stderr


def test_a_ticked_solution_is_validated_with_its_interval(
    browser: Any, url: str, learned: str, shots: Path
) -> None:
    _click_front_point(browser, url, learned)
    click(browser, "pick-validate")
    assert "solutions" in browser.find_element("id", "validate-picked").text
    worlds = browser.find_element("id", "validate-worlds")
    worlds.clear()
    worlds.send_keys("2")
    click(browser, "validate-go")
    cells = wait_for(
        browser,
        "[...document.querySelectorAll('.validation-table tr td')].map(e => e.textContent)",
        240,
    )
    assert any("–" in c and "%" in c for c in cells)  # the 95 % interval
    assert browser.find_element("id", "validate-worlds").get_attribute("value") == "2"
    browser.execute_script("document.querySelector('#validation').scrollIntoView()")
    shot(browser, shots, "validation")


# ---- attacks by web pages ------------------------------------------------------------------

#: A hostile page: on load it tries, against the console its URL names, every way a page can
#: send a state-changing request without the console's consent: a "simple" fetch (text/plain,
#: no preflight; with the cookies of this site too), a JSON fetch (needs a preflight), a form
#: whose text/plain body reads as JSON, and a fetch from a sandboxed frame (`Origin: null`).
#: window.__attacks holds how each ended.
HOSTILE = r"""<!doctype html><html><body><script>
const target = new URLSearchParams(location.search).get("console") + "api/runs";
const form = {task: "tasks/peg.sk", evaluations: "3", worlds: "1", episode: "1",
              optimizer: "random", workers: "1"};
const body = JSON.stringify(form);
const tries = [
  fetch(target, {method: "POST", mode: "no-cors", headers: {"Content-Type": "text/plain"}, body})
    .then(() => "simple fetch sent", (e) => "simple fetch failed " + e),
  fetch(target, {method: "POST", mode: "no-cors", credentials: "include", body})
    .then(() => "simple fetch with cookies sent", (e) => "failed " + e),
  fetch(target, {method: "POST", headers: {"Content-Type": "application/json"}, body})
    .then((r) => "json fetch answered " + r.status, (e) => "json fetch blocked"),
];
const sink = document.createElement("iframe");
sink.name = "sink";
document.body.append(sink);
const post = document.createElement("form");
Object.assign(post, {method: "POST", action: target, enctype: "text/plain", target: "sink"});
const field = document.createElement("input");
field.name = body.slice(0, -1) + ',"run":"';  // the body reads {..., "run":"="}
field.value = '"}';
post.append(field);
document.body.append(post);
tries.push(new Promise((done) => { sink.onload = () => done("form posted"); post.submit(); }));
tries.push(new Promise((done) => addEventListener("message", (ev) => done(ev.data))));
const sandboxed = document.createElement("iframe");
sandboxed.sandbox = "allow-scripts";
sandboxed.srcdoc = "<script>fetch(" + JSON.stringify(target) + ", {method: 'POST', mode: " +
  "'no-cors', body: " + JSON.stringify(body) + "}).then(() => parent.postMessage('null " +
  "origin sent', '*'), (e) => parent.postMessage('null origin failed', '*'))<\/script>";
document.body.append(sandboxed);
Promise.all(tries).then((r) => { window.__attacks = r; });
</script></body></html>
"""


class _Hostile(BaseHTTPRequestHandler):
    def do_GET(self) -> None:  # http.server's name for it
        data = HOSTILE.encode()
        self.send_response(200)
        self.send_header("Content-Type", "text/html; charset=utf-8")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, *args: object) -> None:
        pass


@pytest.fixture(scope="module")
def hostile() -> Iterator[str]:
    """A second HTTP server on another port of 127.0.0.1, serving the hostile page."""
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Hostile)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}/"
    server.shutdown()
    server.server_close()


def _runs(served: Path) -> set[str]:
    folder = served / "runs"
    return {p.name for p in folder.iterdir()} if folder.is_dir() else set()


def test_a_hostile_page_on_another_port_starts_nothing(
    browser: Any, url: str, served: Path, hostile: str
) -> None:
    before = _runs(served)
    browser.get(f"{hostile}?console={url}")
    ended = wait_for(browser, "window.__attacks", 60)
    assert len(ended) == 5 and "form posted" in ended, ended
    assert "json fetch blocked" in ended  # no preflight is granted
    time.sleep(1.0)  # a learner the console started would have made its folder long before
    assert _runs(served) == before, f"a hostile page started {_runs(served) - before}"


def test_a_rebound_name_can_neither_read_nor_drive_the_console(
    browser: Any, url: str, served: Path
) -> None:
    before = _runs(served)
    port = urlsplit(url).port
    browser.get(f"http://{ATTACKER}:{port}/")
    page = browser.find_element("tag name", "body").text
    assert "is not a name of this console" in page and "skilang console" not in page
    answers = browser.execute_async_script(
        """const done = arguments[arguments.length - 1];
        const form = {task: "tasks/peg.sk", evaluations: "3", worlds: "1", episode: "1",
                      optimizer: "random", workers: "1"};
        Promise.all([
          fetch("/api/tasks").then((r) => r.status),
          fetch("/api/runs", {method: "POST", headers: {"Content-Type": "application/json"},
                              body: JSON.stringify(form)}).then((r) => r.status),
        ]).then(done, (e) => done(String(e)));"""
    )
    assert answers == [403, 403]
    assert _runs(served) == before


# ---- the token, and the records the project commits -----------------------------------------


@pytest.fixture(scope="module")
def records(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, str]]:
    """`skilang serve --token` over a copy of the paper's committed records (git's tracked
    files: no scenario.json) and the task files, as a clone has them, and one record whose task
    is gone (`elsewhere/run-0`); yields the URL it printed (with its token) and its base URL."""
    folder = tmp_path_factory.mktemp("records")
    tracked = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "-z", "--", "docs/results/paper", "tasks"],
        capture_output=True,
        check=False,
    )
    if tracked.returncode != 0:
        pytest.skip(f"the committed records need the git checkout: {tracked.stderr.decode()}")
    for name in (n for n in tracked.stdout.decode().split("\0") if n):
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ROOT / name, folder / name)
    # and one whose task is nowhere to be found
    gone = folder / "elsewhere" / "run-0"
    shutil.copytree(folder / "docs" / "results" / "paper" / "push" / "run-0", gone)
    settings = json.loads((gone / "run.json").read_text())
    (gone / "run.json").write_text(json.dumps({**settings, "task_file": "/nowhere/removed.sk"}))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    server = subprocess.Popen(
        [sys.executable, "-m", "skilang", "serve", str(folder), "--port", str(port), "--token"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    assert server.stderr is not None
    line = server.stderr.readline().decode()
    found = re.search(r"(http://127\.0\.0\.1:\d+/)\?token=[\w-]+", line)
    assert found is not None, line
    deadline = time.time() + 60
    while time.time() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        time.sleep(0.1)
    yield found.group(0), found.group(1)
    server.terminate()
    server.wait(10)


def test_the_token_url_opens_the_console_and_leaves_the_address_bar(
    browser: Any, records: tuple[str, str]
) -> None:
    with_token, base = records
    browser.get(base)
    browser.delete_all_cookies()
    browser.get(base)
    assert "needs its token" in browser.find_element("tag name", "body").text
    browser.get(with_token)
    wait_for(browser, "document.querySelectorAll('#run-list [data-run]').length === 21")
    assert browser.execute_script("return location.search") == ""  # off the address bar
    assert "token" not in browser.execute_script("return document.cookie")  # HttpOnly
    # the page's own POSTs carry the cookie and its origin: the form's check answers
    field = browser.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        "api('/api/runs', {task: 'tasks/peg_in_hole.sk', evaluations: '0'})"
        ".then(() => 'started', (e) => e.field).then(done);"
    )
    assert field == "evaluations"
    browser.refresh()  # the cookie alone, without the token in the URL
    wait_for(browser, "document.querySelectorAll('#run-list [data-run]').length === 21")


def test_runs_are_grouped_by_folder_and_a_committed_record_opens(
    browser: Any, records: tuple[str, str]
) -> None:
    with_token, _base = records
    browser.get(with_token + "#/run/docs/results/paper/push/run-3")
    groups = wait_for(
        browser,
        "(() => { const g = [...document.querySelectorAll('#run-list details.run-group')]; "
        "return g.length && g.map((d) => [d.dataset.folder, d.open, "
        "[...d.querySelectorAll('[data-run]')].map((a) => a.textContent.split(' ')[0]).sort()]); "
        "})()",
    )
    by_folder = {folder: (is_open, names) for folder, is_open, names in groups}
    assert set(by_folder) == {
        "docs/results/paper/peg_in_hole", "docs/results/paper/push", "elsewhere",
    }  # fmt: skip
    for folder in ("docs/results/paper/peg_in_hole", "docs/results/paper/push"):
        assert by_folder[folder][1] == [f"run-{k}" for k in range(10)]
    assert by_folder["docs/results/paper/push"][0]  # the group of the run shown is open
    wait_for(browser, "document.querySelector('#recorded')?.textContent === '400 / 400'", 60)
    note = browser.find_element("css selector", "[data-note=recomputed]").text
    assert "scenario.json is absent from the record: recomputed from the task file" in note


def test_a_record_whose_task_is_gone_shows_its_scenario_absent(
    browser: Any, records: tuple[str, str]
) -> None:
    with_token, _base = records
    for tab in ("progress", "front"):
        browser.get(with_token + f"#/run/elsewhere/run-0::{tab}")
        why = wait_for(browser, "document.querySelector('[data-absent]')?.textContent", 60)
        assert "scenario.json: absent from the record" in why and "is not found" in why
        # read in the page in one go: the view re-renders as it polls the record
        absent = wait_for(browser, "document.getElementById('absent')?.textContent", 60)
        assert "400 evaluations are recorded" in absent
        state = wait_for(browser, "document.getElementById('run-state')?.textContent", 60)
        assert state == "done"

"""The web console's server (`skilang serve`) through its HTTP API: what it serves, what it
refuses (paths, bodies, and requests a web page sends: other origins, other Host names, no
token), the run directories it starts, resumes and stops with real learners, and the records
the project commits."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from helpers import ROOT, learn_tiny, peg_without_requirement, rows, skilang, start_console

from skilang.diagnostics import diagnostic_dicts
from skilang.frontend import check_file

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # starlette's note on which httpx the test client prefers
    from starlette.testclient import TestClient

from skilang.console.app import create_app
from skilang.console.processes import lock_holder

if TYPE_CHECKING:
    from skilang.console.security import Guard

TINY = {"evaluations": "3", "worlds": "1", "episode": "1", "optimizer": "random", "workers": "1"}
#: Where the test client says it talks to: the console's default address.
BASE = "http://127.0.0.1:8765"


def console(folder: Path, guard: Guard | None = None, **options: object) -> TestClient:
    """A test client of the console over `folder` (behind `guard`), as a CLI client reaches
    `skilang serve` on its default address: Host 127.0.0.1:8765, no browser headers."""
    app = create_app(folder) if guard is None else create_app(folder, guard)
    return TestClient(app, base_url=BASE, **options)  # type: ignore[arg-type]


@pytest.fixture
def served(tmp_path: Path) -> Path:
    (tmp_path / "tasks").mkdir()
    peg_without_requirement(tmp_path / "tasks")
    (tmp_path / "tasks" / "bad.sk").write_text("world {\n    a: NoSuchType {}\n}\n")
    return tmp_path


@pytest.fixture
def client(served: Path) -> TestClient:
    return console(served)


def _wait(predicate, timeout: float = 120.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return
        time.sleep(0.1)
    raise AssertionError("timed out")


def test_the_page_and_plotly_are_served_from_the_package(client: TestClient) -> None:
    page = client.get("/")
    assert page.status_code == 200 and "/static/plotly.min.js" in page.text
    assert "https://" not in page.text  # offline: nothing from a CDN
    js = client.get("/static/plotly.min.js")
    assert js.status_code == 200 and len(js.content) > 1_000_000
    assert client.get("/static/../app.py").status_code == 404
    assert client.get("/static/app.py").status_code == 404


@pytest.mark.parametrize(
    "name",
    ["../outside.json", "/etc/passwd", "tasks/../../outside.json", "~root/x.json", "a\\..\\b.json",
     "tasks/\0.sk"],
)  # fmt: skip
def test_paths_outside_the_folder_are_refused(client: TestClient, name: str) -> None:
    r = client.get("/files", params={"path": name})
    assert r.status_code == 403, r.text
    assert "outside.json" not in r.text or "refused" in r.json()["error"]


def test_a_symlink_out_of_the_folder_is_refused(served: Path, client: TestClient) -> None:
    outside = served.parent / f"{served.name}-outside"
    outside.mkdir()
    (outside / "secret.json").write_text('{"secret": 1}')
    (served / "link").symlink_to(outside)
    (served / "file-link.json").symlink_to(outside / "secret.json")
    for name in ("link/secret.json", "file-link.json"):
        r = client.get("/files", params={"path": name})
        assert r.status_code == 403 and "secret" not in r.text
    assert client.get("/api/task", params={"path": "link/x.sk"}).status_code == 403


def test_only_known_file_types_are_served(served: Path, client: TestClient) -> None:
    (served / "key.pem").write_text("private")
    r = client.get("/files", params={"path": "key.pem"})
    assert r.status_code == 403 and "private" not in r.text
    assert client.get("/files", params={"path": "tasks/peg.sk"}).status_code == 200


def test_the_task_view_has_check_s_diagnostics(served: Path, client: TestClient) -> None:
    bad = client.get("/api/task", params={"path": "tasks/bad.sk"}).json()
    expected = diagnostic_dicts(check_file(str(served / "tasks" / "bad.sk")).diagnostics)
    assert not bad["ok"] and bad["diagnostics"]
    for got, want in zip(bad["diagnostics"], expected, strict=True):
        assert (got["code"], got["line"], got["column"], got["message"]) == (
            want["code"], want["line"], want["column"], want["message"],
        )  # fmt: skip
        assert f"error[{got['code']}]" in got["text"]


def test_the_task_view_has_plan_tree_and_scenario(client: TestClient) -> None:
    doc = client.get("/api/task", params={"path": "tasks/peg.sk"}).json()
    assert doc["ok"]
    assert [s["skill"] for s in doc["plan"]["steps"]] == ["go_to_linear", "peg_insertion"]
    assert doc["tree"]["root"]["kind"] == "sequence"
    names = {p["name"]: p for p in doc["scenario"]["parameters"]}
    assert names["peg_insertion.radius"]["unit"] == "m"
    assert doc["scenario"]["objectives"][0]["terms"]
    assert doc["scenario"]["randomization"]["starts"][0]["known"]
    assert "<root" in doc["btcpp_xml"]


@pytest.mark.parametrize(
    ("form", "field"),
    [
        ({"evaluations": "0"}, "evaluations"),
        ({"worlds": "1e3"}, "worlds"),
        ({"episode": "nan"}, "episode"),
        ({"optimizer": "sgd"}, "optimizer"),
        ({"executor": "slurm"}, "executor"),
        ({"shell": "rm -rf /"}, "shell"),
        ({"task": "../x.sk"}, "task"),
        ({"task": "tasks/missing.sk"}, "task"),
    ],
)
def test_the_learn_form_is_checked(client: TestClient, form: dict[str, str], field: str) -> None:
    r = client.post("/api/runs", json={"task": "tasks/peg.sk", **form})
    assert r.status_code == 400, r.text
    assert r.json()["field"] == field and r.json()["error"].startswith(field)


def test_a_request_that_is_not_a_json_object_is_refused(client: TestClient) -> None:
    json_type = {"Content-Type": "application/json"}
    assert client.post("/api/runs", content=b"[1]", headers=json_type).status_code == 400
    assert client.post("/api/runs", content=b"{", headers=json_type).status_code == 400
    assert client.post("/api/runs", content=b"x" * (70 << 10), headers=json_type).status_code == 413


@pytest.mark.slow
def test_a_run_started_stopped_and_resumed_from_the_console(
    served: Path, client: TestClient
) -> None:
    r = client.post("/api/runs", json={"task": "tasks/peg.sk", **TINY, "evaluations": "400"})
    assert r.status_code == 202, r.text
    run = served / r.json()["run"]
    _wait(lambda: (run / "evaluations.csv").exists() and len(rows(run)) >= 2)
    listed = {x["path"]: x for x in client.get("/api/runs").json()["runs"]}
    assert listed[r.json()["run"]]["status"]["state"] == "running"
    stopped = client.post("/api/run/stop", json={"run": r.json()["run"]})
    assert stopped.status_code == 200, stopped.text
    _wait(lambda: lock_holder(run) is None, 60)
    done = len(rows(run))
    # the budget runs out in ~35 s of these tiny evaluations, inside the wait: a stop that did
    # not reach the learner shows as 400 rows, and the learner's log says what it did
    log = (run / "console.log").read_text(errors="replace")[-3000:]
    assert done < 400, f"the learner was not stopped; its log:\n{log}"
    doc = client.get("/api/run", params={"path": r.json()["run"]}).json()
    assert doc["status"]["state"] == "stopped" and len(doc["evaluations_list"]) == done, log
    assert client.post("/api/run/stop", json={"run": r.json()["run"]}).status_code == 409

    # two tabs resume at once: one learner, the other request is refused
    answers: list[int] = []

    def resume() -> None:
        body = {"run": r.json()["run"], "evaluations": str(done + 3)}
        answers.append(client.post("/api/run/resume", json=body).status_code)

    threads = [threading.Thread(target=resume) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(answers) == [202, 409]
    _wait(lambda: len(rows(run)) == done + 3 and lock_holder(run) is None)
    ids = [int(x["id"]) for x in rows(run)]
    assert ids == sorted(set(ids)) and len(ids) == done + 3


@pytest.mark.slow
def test_a_console_run_outlives_a_killed_server_and_a_new_server_sees_it(served: Path) -> None:
    import httpx

    server, base = start_console(served)
    try:
        r = httpx.post(
            f"{base}api/runs",
            json={"task": "tasks/peg.sk", **TINY, "evaluations": "8"},
            timeout=60,
        )
        assert r.status_code == 202, r.text
    finally:
        os.killpg(server.pid, signal.SIGKILL)  # the server and everything in its group
        server.wait()
    run = served / r.json()["run"]
    _wait(lambda: (run / "evaluations.csv").exists() and len(rows(run)) >= 1)
    second = console(served)
    state = second.get("/api/run", params={"path": r.json()["run"]}).json()["status"]["state"]
    assert state in ("running", "done")
    _wait(lambda: len(rows(run)) == 8 and lock_holder(run) is None)
    assert (
        second.get("/api/run", params={"path": r.json()["run"]}).json()["status"]["state"] == "done"
    )


@pytest.mark.slow
def test_the_event_stream_sends_evaluations_once_and_resumes_after_the_last(
    served: Path, client: TestClient
) -> None:
    learn_tiny(served / "tasks" / "peg.sk", served / "runs" / "done")
    with client.stream("GET", "/api/run/events", params={"path": "runs/done"}) as stream:
        event = _first_event(stream.iter_lines())
    assert [e["id"] for e in event["data"]["evaluations_list"]] == [0, 1, 2]
    assert event["id"] == "2"
    with client.stream(
        "GET", "/api/run/events", params={"path": "runs/done"}, headers={"Last-Event-ID": "1"}
    ) as stream:
        event = _first_event(stream.iter_lines())
    assert [e["id"] for e in event["data"]["evaluations_list"]] == [2]
    detail = client.get("/api/evaluation", params={"run": "runs/done", "id": 0}).json()
    assert "home" in detail["start_choices"]["known"] and "u1" in detail["start_choices"]["unknown"]
    (world,) = detail["worlds_detail"]
    assert world["start"] in detail["start_choices"]["known"]
    assert detail["units"]["peg_insertion.radius"] == "m"


def _first_event(lines) -> dict:  # type: ignore[no-untyped-def]
    event: dict = {}
    for line in lines:
        if line.startswith("id: "):
            event["id"] = line[4:]
        elif line.startswith("data: "):
            event["data"] = json.loads(line[6:])
        elif not line and "data" in event:
            return event
    raise AssertionError("no event")


@pytest.mark.slow
def test_the_cli_has_serve_help() -> None:
    r = skilang("serve", "--help")
    assert r.returncode == 0 and "127.0.0.1" in r.stdout
    bad = skilang("serve", str(ROOT / "nowhere"))
    assert bad.returncode == 2 and "no such directory" in bad.stderr
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = str(taken.getsockname()[1])
        busy = skilang("serve", str(ROOT), "--port", port, timeout=30)
    assert (
        busy.returncode == 1
        and busy.stderr == f"error: cannot listen on 127.0.0.1:{port}: Address already in use\n"
    )
    for host in ("999.1.1.1", "no-such-host.invalid"):
        r = skilang("serve", str(ROOT), "--host", host, "--port", "8765", timeout=30)
        assert r.returncode == 1 and r.stderr.startswith(f"error: cannot listen on {host}:8765: ")
        assert "Traceback" not in r.stderr


@pytest.mark.parametrize(
    ("form", "field"),
    [
        ({"worlds": "0"}, "worlds"),
        ({"starts": "some"}, "starts"),
        ({"top": "-1"}, "top"),
        ({"ranks": "0,0"}, "ranks"),
        ({"ranks": "1", "top": "2"}, "ranks"),
        ({"seed": "1"}, "seed"),
    ],
)
def test_the_validation_form_is_checked(
    served: Path, client: TestClient, form: dict[str, str], field: str
) -> None:
    run = served / "runs" / "r"
    run.mkdir(parents=True)
    (run / "run.json").write_text("{}")
    r = client.post("/api/validate", json={"run": "runs/r", **form})
    assert r.status_code == 400, r.text
    assert r.json()["field"] == field


@pytest.mark.slow
def test_a_task_edited_since_the_run_is_refused_by_validate_export_and_watch(
    served: Path, client: TestClient
) -> None:
    task = served / "tasks" / "peg.sk"
    out = learn_tiny(task, served / "runs" / "edited", evaluations=2)
    recorded = json.loads((out / "run.json").read_text())["task_hash"]
    assert recorded.startswith("sha256:")
    task.write_text(task.read_text() + "// edited after the run\n")
    for args in (("validate", str(out), "--worlds", "1"), ("export", f"{out}#0")):
        r = skilang(*args)
        assert r.returncode == 1 and "changed since the run" in r.stderr, r.stderr
        assert recorded in r.stderr
    r = client.post("/api/watch", json={"run": "runs/edited", "id": 0})
    assert r.status_code == 400 and "changed since the run" in r.json()["error"]


def test_an_internal_failure_is_one_json_line(
    served: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from skilang.console import task_view

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("the planner crashed\nsecond line")

    monkeypatch.setattr(task_view, "task_document", broken)
    client = console(served, raise_server_exceptions=False)
    r = client.get("/api/task", params={"path": "tasks/peg.sk"})
    assert r.status_code == 500
    assert r.json()["error"] == "internal error: RuntimeError: the planner crashed"


# ---- requests a web page can send: other origins, other names, no token -------------------


def _tree(folder: Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*")}


#: A body per state-changing route that the route would act on were it let through.
POSTS: dict[str, dict[str, object]] = {
    "/api/runs": {"task": "tasks/peg.sk", **TINY},
    "/api/run/resume": {"run": "runs/r"},
    "/api/run/stop": {"run": "runs/r"},
    "/api/validate": {"run": "runs/r", "worlds": "1"},
    "/api/watch": {"run": "runs/r", "id": 0},
    "/api/export": {"run": "runs/r", "rank": "0"},
}


FORM_TYPE = "content-type"


@pytest.mark.parametrize(
    ("headers", "status", "field"),
    [
        # a page on any site: a "simple" request, which the browser sends without asking
        ({"Origin": "http://evil.example", "Content-Type": "text/plain"}, 403, "origin"),
        ({"Origin": "http://evil.example", "Content-Type": "application/json"}, 403, "origin"),
        # a page on another port of this machine (same site: SameSite cookies go along)
        ({"Origin": "http://127.0.0.1:9999", "Content-Type": "text/plain"}, 403, "origin"),
        ({"Origin": "https://127.0.0.1:8766", "Content-Type": "application/json"}, 403, "origin"),
        # a sandboxed frame, a file: page
        ({"Origin": "null", "Content-Type": "text/plain"}, 403, "origin"),
        ({"Origin": "null", "Content-Type": "application/json"}, 403, "origin"),
        # a browser that sent no Origin but says where the request comes from
        ({"Sec-Fetch-Site": "cross-site", "Content-Type": "text/plain"}, 403, "origin"),
        ({"Sec-Fetch-Site": "same-site", "Content-Type": "application/json"}, 403, "origin"),
        ({"Referer": "http://evil.example/a", "Content-Type": "application/json"}, 403, "origin"),
        # the console's own origin, but a type a form or a simple fetch can send
        ({"Origin": BASE, "Content-Type": "text/plain"}, 415, FORM_TYPE),
        ({"Origin": BASE, "Content-Type": "application/x-www-form-urlencoded"}, 415, FORM_TYPE),
        ({"Origin": BASE, "Content-Type": "multipart/form-data; boundary=x"}, 415, FORM_TYPE),
        ({"Content-Type": "text/plain"}, 415, FORM_TYPE),
    ],
)
def test_a_state_changing_request_from_another_origin_is_refused(
    served: Path, client: TestClient, headers: dict[str, str], status: int, field: str
) -> None:
    run = served / "runs" / "r"
    run.mkdir(parents=True)
    (run / "run.json").write_text("{}")
    before = _tree(served)
    for path, body in POSTS.items():
        r = client.post(path, content=json.dumps(body).encode(), headers=headers)
        assert (r.status_code, r.json()["field"]) == (status, field), (path, r.text)
    assert _tree(served) == before  # nothing started, nothing written


@pytest.mark.parametrize(
    ("host", "headers"),
    [
        ("127.0.0.1:8765", {"Origin": BASE}),
        ("localhost:8765", {"Origin": "http://localhost:8765"}),
        ("[::1]:8765", {"Origin": "http://[::1]:8765"}),
        ("127.0.0.1:8765", {"Sec-Fetch-Site": "same-origin", "Referer": BASE + "/#/"}),
        ("127.0.0.1:8765", {}),  # curl, a script: no browser headers
    ],
)
def test_the_console_s_own_page_and_cli_clients_are_let_through(
    client: TestClient, host: str, headers: dict[str, str]
) -> None:
    form = {"task": "tasks/peg.sk", "evaluations": "0"}
    r = client.post("/api/runs", json=form, headers={"Host": host, **headers})
    assert r.status_code == 400 and r.json()["field"] == "evaluations", r.text


@pytest.mark.parametrize(
    "host",
    ["attacker.example", "attacker.example:8765", "localhost.attacker.example:8765",
     "127.0.0.1.nip.io:8765", "127.0.0.2:8765", "[::1", "a:b:c"],
)  # fmt: skip
def test_a_request_naming_another_host_is_refused(
    served: Path, client: TestClient, host: str
) -> None:
    """DNS rebinding: a page of attacker.example, whose name now points at 127.0.0.1, reaches
    the console as its own origin; its requests still carry its name."""
    before = _tree(served)
    for path in ("/", "/api/tasks", "/api/runs", "/api/task?path=tasks/peg.sk",
                 "/files?path=tasks/peg.sk", "/static/console.js"):  # fmt: skip
        r = client.get(path, headers={"Host": host})
        assert r.status_code == 403 and "peg" not in r.text, (path, r.text)
    r = client.post("/api/runs", json={"task": "tasks/peg.sk", **TINY}, headers={"Host": host})
    assert r.status_code == 403 and r.json()["field"] == "host"
    assert _tree(served) == before


def test_the_names_a_console_answers_to(served: Path) -> None:
    from skilang.console.security import Guard

    def status(guard: Guard, host: str) -> int:
        auth = {"Authorization": f"Token {guard.token}"} if guard.token else {}
        return console(served, guard).get("/api/tasks", headers={"Host": host, **auth}).status_code

    loopback = Guard.for_address("127.0.0.1", 8765)
    for host in ("127.0.0.1:8765", "localhost", "LOCALHOST:8765", "localhost.:8765", "[::1]:80"):
        assert status(loopback, host) == 200, host
    named = Guard.for_address("127.0.0.1", 8765, allow_hosts=["robot-cell.lan", "Proxy.Example."])
    assert status(named, "robot-cell.lan:8765") == status(named, "proxy.example") == 200
    assert status(named, "other.lan:8765") == 403
    # every interface: any address literal of it, but no one else's name
    everywhere = Guard.for_address("0.0.0.0", 8765, token="t0ken")
    for host in ("10.1.2.3:8765", "[fe80::1]:8765", "127.0.0.1:8765", "localhost:8765"):
        assert status(everywhere, host) == 200, host
    assert status(everywhere, "attacker.example:8765") == 403
    # one network address: that one only (loopback is not listened on)
    lan = Guard.for_address("192.168.1.5", 8765, token="t0ken")
    assert status(lan, "192.168.1.5:8765") == 200
    assert status(lan, "127.0.0.1:8765") == status(lan, "attacker.example") == 403


def test_the_token_is_needed_and_set_as_a_strict_http_only_cookie(served: Path) -> None:
    from skilang.console.security import Guard, cookie_name

    client = console(served, Guard.for_address("127.0.0.1", 8765, token="s3cret-t0ken"))
    for path in ("/", "/api/runs", "/api/tasks", "/static/console.js", "/files?path=tasks/peg.sk"):
        r = client.get(path)
        assert r.status_code == 401 and "token" in r.text and "peg" not in r.text, path
    assert client.get("/?token=wrong").status_code == 401
    assert client.get("/api/runs", headers={"Authorization": "Token wrong"}).status_code == 401
    ok = client.get("/api/runs", headers={"Authorization": "Token s3cret-t0ken"})
    assert ok.status_code == 200
    form = {"task": "tasks/peg.sk", **TINY}
    # a token in a POST's URL is not one (a page could put it there only if it knew it anyway,
    # but URLs end up in logs): refused, nothing started
    r = client.post("/api/runs?token=s3cret-t0ken", json=form)
    assert r.status_code == 401 and not (served / "runs").exists()
    page = client.get("/?token=s3cret-t0ken")
    assert page.status_code == 200 and "console.js" in page.text
    cookie = page.headers["set-cookie"]
    assert cookie.startswith(f"{cookie_name(8765)}=s3cret-t0ken;")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Path=/" in cookie
    assert client.get("/api/runs").status_code == 200  # the cookie from now on
    r = client.post("/api/runs", json={**form, "evaluations": "0"})
    assert r.status_code == 400 and r.json()["field"] == "evaluations"
    # found among the other local apps' cookies for 127.0.0.1, however odd theirs are
    guard = Guard.for_address("127.0.0.1", 8765, token="s3cret-t0ken")
    jar = f'app="{{\\"a\\": [1, 2]}}"; x=\x7f,; {cookie_name(8765)}=s3cret-t0ken; y=z'
    assert console(served, guard).get("/api/runs", headers={"Cookie": jar}).status_code == 200
    # the cookie does not excuse another origin
    r = client.post("/api/runs", json=form, headers={"Origin": "http://127.0.0.1:9999"})
    assert r.status_code == 403 and not (served / "runs").exists()


def _serve(folder: Path, *options: str) -> tuple[subprocess.Popen[bytes], int, str]:
    """A real `skilang serve folder OPTIONS` on a free port; returns it, the port and the line
    it printed, once it accepts connections."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    server = subprocess.Popen(
        [sys.executable, "-m", "skilang", "serve", str(folder), "--port", str(port), *options],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    assert server.stderr is not None
    line = server.stderr.readline().decode()
    deadline = time.time() + 60
    while time.time() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return server, port, line
        assert server.poll() is None, line + server.stderr.read().decode()
        time.sleep(0.1)
    server.kill()
    raise AssertionError(f"the console did not start: {line}")


@pytest.mark.parametrize(
    ("options", "needs_token"),
    [((), False), (("--token",), True), (("--host", "0.0.0.0"), True)],
)
def test_serve_prints_its_token_and_needs_it_off_loopback(
    served: Path, options: tuple[str, ...], needs_token: bool
) -> None:
    import httpx

    server, port, line = _serve(served, *options)
    try:
        found = re.search(r"http://(\S+?):(\d+)/\?token=([\w-]+)", line)
        assert (found is not None) == needs_token, line
        api = f"http://127.0.0.1:{port}/api/runs"
        assert httpx.get(api, timeout=30).status_code == (401 if needs_token else 200)
        if found is not None:
            token = found.group(3)
            assert len(token) >= 40 and int(found.group(2)) == port
            ok = httpx.get(api, headers={"Authorization": f"Token {token}"}, timeout=30)
            assert ok.status_code == 200
            page = httpx.get(f"http://127.0.0.1:{port}/?token={token}", timeout=30)
            assert page.status_code == 200 and "HttpOnly" in page.headers["set-cookie"]
        rebound = httpx.get(api, headers={"Host": f"attacker.example:{port}"}, timeout=30)
        assert rebound.status_code == 403
    finally:
        server.terminate()
        server.wait(30)


def test_serve_refuses_a_bad_allow_host() -> None:
    for bad in ("host:8765", "http://host/", ""):
        r = skilang("serve", str(ROOT), "--allow-host", bad)
        assert r.returncode == 2 and "--allow-host" in r.stderr, r.stderr
    assert "--allow-host" in skilang("serve", "--help").stdout


# ---- bodies: types, depth, size ------------------------------------------------------------


@pytest.mark.parametrize(
    ("path", "body", "field"),
    [
        ("/api/runs", {"task": "tasks/peg.sk", "optimizer": ["gp"]}, "optimizer"),
        ("/api/runs", {"task": "tasks/peg.sk", "evaluations": True}, "evaluations"),
        ("/api/run/stop", {"run": ["runs/r"]}, "run"),
        ("/api/run/resume", {"run": {"path": "runs/r"}}, "run"),
        ("/api/validate", {"run": "runs/r", "ranks": [[0], 1]}, "ranks"),
        ("/api/watch", {"run": "runs/r", "id": [0]}, "id"),
        ("/api/watch", {"run": "runs/r", "id": 0, "camera": {"tool": 1}}, "camera"),
        ("/api/export", {"run": "runs/r", "rank": ["chosen"]}, "rank"),
        ("/api/export", {"run": "runs/r", "rank": "0", "into": "/tmp"}, "into"),
    ],
)
def test_a_field_of_the_wrong_type_is_a_400_naming_it(
    served: Path, client: TestClient, path: str, body: dict[str, object], field: str
) -> None:
    run = served / "runs" / "r"
    run.mkdir(parents=True)
    (run / "run.json").write_text("{}")
    r = client.post(path, json=body)
    assert r.status_code == 400, r.text
    assert r.json()["field"] == field and r.json()["error"].startswith(f"{field}: "), r.text
    assert "'" not in r.json()["error"]  # the field's type in words, not a Python repr


@pytest.mark.parametrize(
    "body",
    [b"[" * 30_000 + b"]" * 30_000, b'{"a":' * 10_000 + b"1" + b"}" * 10_000,
     b'{"task": ' + b"[" * 65 + b"]" * 65 + b"}"],
)  # fmt: skip
def test_a_deeply_nested_body_is_a_clear_400(client: TestClient, body: bytes) -> None:
    assert len(body) <= 64 << 10
    r = client.post("/api/runs", content=body, headers={"Content-Type": "application/json"})
    assert r.status_code == 400, r.text
    assert r.json()["error"] == "the request body: nested deeper than 64 levels"
    # 64 levels are still read (and the field's type refused)
    ok = b'{"task": ' + b"[" * 63 + b"]" * 63 + b"}"
    r = client.post("/api/runs", content=ok, headers={"Content-Type": "application/json"})
    assert r.status_code == 400 and r.json()["field"] == "task"


def test_a_huge_body_is_a_413_however_it_is_sent(client: TestClient) -> None:
    def chunks():  # type: ignore[no-untyped-def]
        for _ in range(1024):  # 64 MiB, without a Content-Length
            yield b" " * (64 << 10)

    headers = {"Content-Type": "application/json"}
    for content in (b"{" + b" " * (1 << 20) + b"}", chunks()):
        r = client.post("/api/runs", content=content, headers=headers)
        assert r.status_code == 413, r.text
        assert r.json()["error"] == "the request body is larger than 64 KiB"


# ---- symbolic links out of the folder ------------------------------------------------------


def test_a_symlink_to_a_system_file_is_left_out_unnamed(served: Path, client: TestClient) -> None:
    (served / "pw.sk").symlink_to("/etc/passwd")
    (served / "tasks" / "dangling.sk").symlink_to(served / "nowhere.sk")
    (served / "tasks" / "alias.sk").symlink_to(served / "tasks" / "peg.sk")  # inside: kept
    run = served / "runs" / "linked"
    run.mkdir(parents=True)
    settings = json.loads((_one_record() / "run.json").read_text())
    (run / "run.json").write_text(json.dumps(settings))
    (run / "evaluations.csv").symlink_to("/etc/passwd")
    r = client.get("/api/tasks")
    assert r.status_code == 200, r.text
    listed = [t["path"] for t in r.json()["tasks"]]
    assert listed == ["tasks/alias.sk", "tasks/bad.sk", "tasks/peg.sk"]
    assert "passwd" not in r.text
    for path in ("pw.sk", "tasks/dangling.sk"):
        r = client.get("/api/task", params={"path": path})
        assert r.status_code in (403, 404) and "passwd" not in r.text, r.text
    runs = client.get("/api/runs")
    assert runs.status_code == 200
    (entry,) = runs.json()["runs"]
    assert "symbolic link out of the served folder" in entry["error"]
    for path, params in (("/api/run", {"path": "runs/linked"}),
                         ("/api/evaluation", {"run": "runs/linked", "id": "0"})):  # fmt: skip
        r = client.get(path, params=params)
        assert r.status_code == 403 and "evaluations.csv" in r.text, r.text
        assert "root:" not in r.text and "passwd" not in r.text


# ---- the records the project commits ---------------------------------------------------------

#: The folders whose runs the project commits (their records without what the task rebuilds).
#: (docs/results/paper-unraced: the paper experiments as learned before racing was the default)
COMMITTED = ("docs/results/paper", "docs/results/paper-unraced", "benchmarks/results/optimizers")


def _tracked(*paths: str) -> list[str]:
    r = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "-z", "--", *paths],
        capture_output=True,
        check=False,
    )
    if r.returncode != 0:
        pytest.skip(f"the committed records need the git checkout: {r.stderr.decode().strip()}")
    return [f for f in r.stdout.decode().split("\0") if f]


def committed_records(into: Path) -> list[str]:
    """The committed records and the task files, copied into `into` as a clone has them
    (git's tracked files only); returns the run folders' names, sorted."""
    for name in _tracked(*COMMITTED, "tasks"):
        (into / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ROOT / name, into / name)
    return sorted(str(Path(n).parent) for n in _tracked(*COMMITTED) if n.endswith("/run.json"))


def _one_record() -> Path:
    return ROOT / "docs" / "results" / "paper" / "peg_in_hole" / "run-0"


@pytest.mark.slow
def test_every_committed_record_opens(tmp_path: Path) -> None:
    names = committed_records(tmp_path)
    assert len(names) >= 100 and not any((tmp_path / n / "scenario.json").exists() for n in names)
    client = console(tmp_path)
    listed = client.get("/api/runs").json()["runs"]
    assert sorted(x["path"] for x in listed) == names
    # grouped by folder: ten `run-0`s, each in its own
    assert all(x["folder"] == x["path"].rpartition("/")[0] for x in listed)
    assert len({(x["folder"], x["name"]) for x in listed}) == len(listed)
    for name in names:
        r = client.get("/api/run", params={"path": name})
        assert r.status_code == 200, (name, r.text)
        doc = r.json()
        assert doc["absent"] == {}, (name, doc["absent"])
        assert len(doc["evaluations_list"]) == doc["recorded"] == doc["settings"]["recorded"] > 0
        assert doc["parameters"] and doc["objectives"]
        # as recorded where that path exists (the machine that made it), else under the clone;
        # a path relative to the run (as run.json stores it now) is read under the clone
        task = Path(doc["settings"]["task_file"])
        if task.is_relative_to(tmp_path.resolve()):
            assert doc["task"] == task.relative_to(tmp_path.resolve()).as_posix(), name
        else:
            assert doc["task"] == (str(task) if task.exists() else f"tasks/{task.name}")
        assert "scenario.json is absent from the record: recomputed" in doc["notes"][0]
    detail = client.get("/api/evaluation", params={"run": names[0], "id": 0})
    assert detail.status_code == 200 and detail.json()["worlds_detail"], detail.text


@pytest.mark.slow
def test_a_raced_record_s_front_is_the_learner_s(tmp_path: Path) -> None:
    """The committed paper records are raced: an evaluation that succeeded in its one world is
    not feasible (its worlds cannot show 90 %), so the console's front, feasible count and
    rows are the learner's (summary.json), not those of the bare rate."""
    for name in _tracked("docs/results/paper/peg_in_hole/run-0", "tasks"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ROOT / name, tmp_path / name)
    run = "docs/results/paper/peg_in_hole/run-0"
    summary = json.loads((ROOT / run / "summary.json").read_text())
    assert summary["requirement"]["raced_worlds"] == 15
    doc = console(tmp_path).get("/api/run", params={"path": run}).json()
    assert sorted(doc["front"]) == sorted(e["id"] for e in summary["front"])
    assert doc["feasible"] == summary["requirement"]["feasible_evaluations"]
    lucky = [e for e in doc["evaluations_list"] if e["worlds"] == 1 and e["success_rate"] == 1.0]
    assert lucky and not any(e["feasible"] for e in lucky)
    assert doc["requirement"] == 0.9


def _clone_of_one_record(into: Path, task_file: str, with_tasks: bool = True) -> str:
    """One committed record (docs/results/paper/peg_in_hole/run-0) copied into `into`, its
    run.json naming `task_file`; returns its name."""
    for name in _tracked(str(_one_record().relative_to(ROOT)), *(["tasks"] if with_tasks else [])):
        (into / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ROOT / name, into / name)
    run = into / _one_record().relative_to(ROOT)
    settings = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({**settings, "task_file": task_file}))
    return run.relative_to(into).as_posix()


@pytest.mark.slow
def test_a_task_path_from_another_machine_is_followed_relative_to_the_run(tmp_path: Path) -> None:
    # a fresh run: a committed record's task hash holds only while the standard library it
    # was learned with is unchanged, and export checks it
    clone = tmp_path / "clone"
    (clone / "tasks").mkdir(parents=True)
    run = learn_tiny(peg_without_requirement(clone / "tasks"), clone / "runs" / "r", 2)
    settings = json.loads((run / "run.json").read_text())
    foreign = {**settings, "task_file": "/home/someone/skilang/tasks/peg.sk"}
    (run / "run.json").write_text(json.dumps(foreign))
    (run / "scenario.json").unlink()  # as in the committed records: recomputed from the task
    name = "runs/r"
    doc = console(clone).get("/api/run", params={"path": name}).json()
    assert doc["task"] == "tasks/peg.sk" and doc["absent"] == {}
    assert str(clone / "tasks" / "peg.sk") in doc["notes"][0]
    assert len(doc["evaluations_list"]) == 2
    # the command line follows it as well: export compiles the run's task (content hash checked)
    exported = skilang("export", f"{clone / name}#0", "--out", str(tmp_path / "policy.json"))
    assert exported.returncode == 0, exported.stderr


def test_a_record_whose_task_is_gone_shows_its_scenario_absent(tmp_path: Path) -> None:
    name = _clone_of_one_record(tmp_path, "/nowhere/skilang/tasks/peg_in_hole.sk", False)
    client = console(tmp_path)
    r = client.get("/api/run", params={"path": name})
    assert r.status_code == 200, r.text
    doc = r.json()
    assert "is not found" in doc["absent"]["scenario.json"] and doc["evaluations_list"] == []
    recorded = json.loads((_one_record() / "run.json").read_text())
    assert doc["recorded"] == recorded["recorded"] > 0
    assert doc["settings"]["evaluations"] == recorded["evaluations"]
    r = client.get("/api/evaluation", params={"run": name, "id": 0})
    assert r.status_code == 422 and "scenario.json: absent" in r.json()["error"]


@pytest.mark.slow
def test_a_new_run_stores_its_task_relative_so_a_moved_tree_follows_it(tmp_path: Path) -> None:
    tree = tmp_path / "a"
    (tree / "tasks").mkdir(parents=True)
    learn_tiny(peg_without_requirement(tree / "tasks"), tree / "runs" / "r", evaluations=2)
    assert json.loads((tree / "runs" / "r" / "run.json").read_text())["task_file"] == (
        "../../tasks/peg.sk"
    )
    moved = tmp_path / "b"
    shutil.move(tree, moved)
    doc = console(moved).get("/api/run", params={"path": "runs/r"}).json()
    assert doc["task"] == "tasks/peg.sk" and len(doc["evaluations_list"]) == 2
    run = moved / "runs" / "r"
    resumed = skilang("learn", "--resume", str(run), "--evaluations", "3", "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert len(rows(run)) == 3
    stored = json.loads((run / "run.json").read_text())
    assert stored["task_file"] == "../../tasks/peg.sk"
    # and where it is now, for a run directory copied away from its tree
    assert stored["task_file_absolute"] == str((moved / "tasks" / "peg.sk").resolve())


# ---- children ------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_learner_the_console_stopped_is_reaped(served: Path) -> None:
    import httpx

    server, base = start_console(served)
    pid = None
    try:
        form = {"task": "tasks/peg.sk", **TINY, "evaluations": "400"}
        r = httpx.post(f"{base}api/runs", json=form, timeout=60)
        assert r.status_code == 202, r.text
        run = served / r.json()["run"]
        _wait(lambda: lock_holder(run) is not None, 60)
        stopped = httpx.post(f"{base}api/run/stop", json={"run": r.json()["run"]}, timeout=60)
        assert stopped.status_code == 200, stopped.text
        pid = stopped.json()["interrupted"]
        # no request from here on: the server must reap its child by itself
        try:
            _wait(lambda: not Path(f"/proc/{pid}").exists(), 60)
        except AssertionError:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            raise AssertionError(f"the stopped learner {pid} is left in state {state}") from None
    finally:
        if pid is not None and Path(f"/proc/{pid}").exists():
            os.kill(pid, signal.SIGKILL)
        server.terminate()
        server.wait(30)


def test_the_console_reads_its_records_bounded(tmp_path: Path) -> None:
    """The files the console reads from a served folder (a child's console.json, a watch's
    result.json, a run's summary.json) may be anyone's: nested 6 KB deep they are taken as
    absent or damaged (the shared bounded reader), never a RecursionError and a 500."""
    from skilang.console import processes, runs, watch
    from skilang.console.paths import Root

    nested = b"[" * 6000 + b"]" * 6000
    folder = tmp_path / "w"
    folder.mkdir()
    (folder / processes.LAUNCH).write_bytes(nested)
    assert processes.launch_record(folder) is None
    (folder / watch.VIDEO).write_bytes(b"")
    (folder / watch.SERIES).write_bytes(b"{}")
    (folder / watch.RESULT).write_bytes(nested)
    assert watch.state(Root(tmp_path), folder)["result"] is None
    (folder / runs.SUMMARY).write_bytes(nested)
    assert runs._summary_objectives(folder) is None

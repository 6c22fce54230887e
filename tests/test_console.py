"""The web console's server (`skilang serve`) through its HTTP API: what it serves, what it
refuses, and the run directories it starts, resumes and stops with real learners."""

from __future__ import annotations

import json
import os
import signal
import socket
import threading
import time
import warnings
from pathlib import Path

import pytest
from helpers import ROOT, learn_tiny, peg_without_requirement, rows, skilang, start_console

from skilang.diagnostics import diagnostic_dicts
from skilang.frontend import check_file

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # starlette's note on which httpx the test client prefers
    from starlette.testclient import TestClient

from skilang.console.app import create_app
from skilang.console.processes import lock_holder

TINY = {"evaluations": "3", "worlds": "1", "episode": "1", "optimizer": "random", "workers": "1"}


@pytest.fixture
def served(tmp_path: Path) -> Path:
    (tmp_path / "tasks").mkdir()
    peg_without_requirement(tmp_path / "tasks")
    (tmp_path / "tasks" / "bad.sk").write_text("world {\n    a: NoSuchType {}\n}\n")
    return tmp_path


@pytest.fixture
def client(served: Path) -> TestClient:
    return TestClient(create_app(served))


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
    assert client.post("/api/runs", content=b"[1]").status_code == 400
    assert client.post("/api/runs", content=b"{").status_code == 400
    assert client.post("/api/runs", content=b"x" * (70 << 10)).status_code == 413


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
    second = TestClient(create_app(served))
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
    client = TestClient(create_app(served), raise_server_exceptions=False)
    r = client.get("/api/task", params={"path": "tasks/peg.sk"})
    assert r.status_code == 500
    assert r.json()["error"] == "internal error: RuntimeError: the planner crashed"

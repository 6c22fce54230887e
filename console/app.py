"""The web console's HTTP application (Starlette): one page, a JSON API, a server-sent event
stream per run, and the files of the served folder that the views link to.

The server keeps nothing a restart loses: every answer is read from the served folder (task
files, run directories), and what it starts runs in processes of their own. All paths come in
as names relative to the folder and pass `Root.resolve`. Every request first passes the guard
(security.py: Host, token, Origin, Content-Type); every body is a bounded, flat JSON object
whose fields have the types their form says (`FORMS`).
"""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path
from typing import Any

import anyio
from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response, StreamingResponse
from starlette.routing import Route

from skilang.console import export, launch, runs, task_view, watch
from skilang.console.paths import PathRefused, Root
from skilang.console.security import Guard, GuardMiddleware
from skilang.jsonio import JSONInputError, loads_bounded

STATIC = Path(__file__).parent / "static"
#: The page's own files (a fixed set: nothing else is served from the package).
PAGE_FILES = {"console.js": "text/javascript", "console.css": "text/css"}
#: The file types the page may fetch from the served folder, by suffix.
SERVED_TYPES = {
    ".webm": "video/webm",
    ".mp4": "video/mp4",
    ".json": "application/json",
    ".png": "image/png",
    ".csv": "text/csv",
    ".txt": "text/plain",
    ".xml": "application/xml",
    ".sk": "text/plain",
    ".log": "text/plain",
}
POLL_S = 0.5
MAX_BODY = 64 << 10

#: The JSON types a form field takes: a text field a string or a number (the page sends
#: strings, scripts may send numbers), a name (a path, a choice) a string; `null` is "not
#: given". Fields not listed are refused.
TEXT: tuple[type, ...] = (str, int, float)
NAME: tuple[type, ...] = (str,)
_LEARN = {**{name: TEXT for name in launch.FIELDS}, "optimizer": NAME, "executor": NAME}
FORMS: dict[str, dict[str, tuple[type, ...]]] = {
    "start": {"task": NAME, **_LEARN},
    "resume": {"run": NAME, **_LEARN},
    "stop": {"run": NAME},
    "validate": {"run": NAME, "worlds": TEXT, "starts": NAME, "top": TEXT, "ranks": (*TEXT, list)},
    "watch": {"run": NAME, "id": TEXT, "seed": TEXT, "start": NAME, "camera": NAME},
    "export": {"run": NAME, "rank": TEXT},
}
_JSON_NAMES = {
    str: "a string", int: "a number", float: "a number", list: "a list", dict: "an object",
}  # fmt: skip


class ApiError(Exception):
    def __init__(self, status: int, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.status, self.message, self.field = status, message, field


def _json(data: Any, status: int = 200) -> JSONResponse:
    return JSONResponse(_clean(data), status_code=status)


def _clean(x: Any) -> Any:
    """JSON has no NaN or infinity: they become null."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    return x


def _root(request: Request) -> Root:
    root: Root = request.app.state.root
    return root


def _path(request: Request, name: str | None, what: str = "path") -> Path:
    if name is None:
        raise ApiError(400, f"{what}: missing", what)
    try:
        return _root(request).resolve(name)
    except PathRefused as exc:
        raise ApiError(403, f"{what}: {exc}", what) from None
    except FileNotFoundError:
        raise ApiError(404, f"{what}: no such file or folder in the served folder", what) from None


def _run_folder(request: Request, name: str | None) -> Path:
    folder = _path(request, name, "run")
    if not folder.is_dir() or not runs.is_run(folder):
        raise ApiError(404, "run: not a learning run directory", "run")
    links = runs.leaving_links(_root(request), folder)
    if links:  # their targets' content would show in what the run's records say
        raise ApiError(
            403, f"run: {', '.join(links)}: a symbolic link out of the served folder", "run"
        )
    return folder


def _type_name(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    return _JSON_NAMES.get(type(value), type(value).__name__)


def _check_fields(data: dict[str, Any], form: str) -> None:
    """Every field of `data` is one of form `form`'s with a type it takes (400 naming the
    field otherwise): what the handlers then read is a string, a number or a flat list."""
    fields = FORMS[form]
    for name, value in data.items():
        if name not in fields:
            raise ApiError(400, f"{name}: not a field of this form", name)
        want = fields[name]
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, want):
            wanted = " or ".join(dict.fromkeys(_JSON_NAMES[t] for t in want))
            raise ApiError(400, f"{name}: expected {wanted}, got {_type_name(value)}", name)
        if isinstance(value, list) and any(
            isinstance(v, bool) or not isinstance(v, TEXT) for v in value
        ):
            raise ApiError(400, f"{name}: a list of numbers or strings", name)


async def _body(request: Request, form: str) -> dict[str, Any]:
    """The request's body: a JSON object of at most MAX_BODY bytes and MAX_DEPTH levels with
    the fields of `form` (413 / 400 with a clear message otherwise). Read in chunks, so a huge
    body is refused without being held."""
    length = request.headers.get("content-length")
    if length is not None and (not length.isascii() or not length.isdigit()):
        raise ApiError(400, "Content-Length: not a whole number")
    if length is not None and int(length) > MAX_BODY:
        raise ApiError(413, f"the request body is larger than {MAX_BODY >> 10} KiB")
    raw = bytearray()
    async for chunk in request.stream():
        raw += chunk
        if len(raw) > MAX_BODY:
            raise ApiError(413, f"the request body is larger than {MAX_BODY >> 10} KiB")
    try:
        data = loads_bounded(bytes(raw) or b"{}", max_bytes=MAX_BODY, what="the request body")
    except JSONInputError as exc:  # too deep, not UTF-8, not JSON: the reader's own words
        raise ApiError(400, str(exc)) from None
    if not isinstance(data, dict):
        raise ApiError(400, "the request body must be a JSON object")
    _check_fields(data, form)
    return data


async def _threaded(fn: Any, *args: Any, **kwargs: Any) -> Any:
    """Runs blocking work (compiling, reading records) off the event loop."""
    return await anyio.to_thread.run_sync(lambda: fn(*args, **kwargs))


# ---- pages and files ----------------------------------------------------------------------


async def index(request: Request) -> Response:
    return FileResponse(STATIC / "index.html", media_type="text/html")


async def page_file(request: Request) -> Response:
    name = request.path_params["name"]
    if name == "plotly.min.js":
        return FileResponse(_plotly_js(), media_type="text/javascript")
    if name not in PAGE_FILES:
        raise ApiError(404, "no such page file")
    return FileResponse(STATIC / name, media_type=PAGE_FILES[name])


def _plotly_js() -> Path:
    """Plotly's JavaScript as its Python package ships it: the console works offline."""
    import plotly  # type: ignore[import-untyped]

    return Path(plotly.__file__).parent / "package_data" / "plotly.min.js"


async def served_file(request: Request) -> Response:
    path = _path(request, request.query_params.get("path"))
    kind = SERVED_TYPES.get(path.suffix.lower())
    if not path.is_file() or kind is None:
        raise ApiError(403, f"path: only {', '.join(sorted(SERVED_TYPES))} files are served")
    return FileResponse(path, media_type=kind)


# ---- tasks --------------------------------------------------------------------------------


async def tasks(request: Request) -> Response:
    return _json({"tasks": await _threaded(task_view.list_tasks, _root(request))})


async def task(request: Request) -> Response:
    name = request.query_params.get("path")
    _path(request, name)
    try:
        return _json(await _threaded(task_view.task_document, _root(request), name))
    except FileNotFoundError:
        raise ApiError(404, "path: not a .sk file", "path") from None


# ---- runs ---------------------------------------------------------------------------------


async def run_list(request: Request) -> Response:
    return _json({"runs": await _threaded(runs.list_runs, _root(request))})


async def _launched(request: Request, job: Any, *args: Any) -> Response:
    """Runs a start or resume; its refusals become 400 (a field), 409 (busy) or 422 (the
    learner ended at once, with its words)."""
    try:
        folder = await _threaded(job, _root(request), *args)
    except launch.FormError as exc:
        raise ApiError(400, str(exc), exc.field) from None
    except launch.Busy as exc:
        raise ApiError(409, str(exc)) from None
    except RuntimeError as exc:
        raise ApiError(422, f"the learner stopped at once: {exc}") from None
    return _json({"run": _root(request).name_of(folder)}, 202)


async def run_start(request: Request) -> Response:
    return await _launched(request, launch.start, await _body(request, "start"))


async def run_resume(request: Request) -> Response:
    form = await _body(request, "resume")
    return await _launched(request, launch.resume, _run_folder(request, form.get("run")), form)


async def run_stop(request: Request) -> Response:
    form = await _body(request, "stop")
    folder = _run_folder(request, form.get("run"))
    try:
        pid = await _threaded(launch.stop, folder)
    except LookupError as exc:
        raise ApiError(409, str(exc)) from None
    return _json({"run": _root(request).name_of(folder), "interrupted": pid})


def _since(request: Request) -> int:
    text = request.headers.get("last-event-id") or request.query_params.get("since") or "-1"
    try:
        return max(int(text), -1)
    except ValueError:
        raise ApiError(400, "since: a whole number") from None


async def run_view(request: Request) -> Response:
    folder = _run_folder(request, request.query_params.get("path"))
    try:
        return _json(
            await _threaded(runs.run_document, _root(request), folder, since=_since(request))
        )
    except runs.RunUnreadable as exc:
        raise ApiError(422, str(exc)) from None


def _signature(folder: Path) -> tuple[Any, ...]:
    """What changes when a run records an evaluation, stops, starts or is validated."""
    stats: list[tuple[int, int] | None] = []
    for name in ("evaluations.csv", "run.json", "validation-known.json", "validation-all.json"):
        try:
            st = (folder / name).stat()
            stats.append((st.st_size, st.st_mtime_ns))
        except OSError:
            stats.append(None)
    status = runs.status_of(folder, None, 0)["state"]
    return (*stats, status)


async def run_events(request: Request) -> Response:
    """Server-sent events: a `run` event whenever the run changes, carrying the evaluations
    recorded since the last one the page has (`Last-Event-ID`: the browser sends it when it
    reconnects, so nothing is missed or sent twice), its status, front and curve."""
    folder = _run_folder(request, request.query_params.get("path"))
    root = _root(request)
    since = _since(request)

    async def stream() -> Any:
        nonlocal since
        seen: tuple[Any, ...] | None = None
        yield "retry: 1000\n\n"
        while not await request.is_disconnected():
            signature = await _threaded(_signature, folder)
            if signature != seen:
                seen = signature
                try:
                    doc = await _threaded(runs.run_document, root, folder, since=since)
                except runs.RunUnreadable as exc:
                    yield f"event: problem\ndata: {json.dumps(str(exc))}\n\n"
                else:
                    if doc["evaluations_list"]:
                        since = doc["evaluations_list"][-1]["id"]
                    yield f"id: {since}\nevent: run\ndata: {json.dumps(_clean(doc))}\n\n"
            await asyncio.sleep(POLL_S)

    return StreamingResponse(
        stream(),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"},
    )


async def evaluation(request: Request) -> Response:
    folder = _run_folder(request, request.query_params.get("run"))
    try:
        eid = int(request.query_params.get("id", ""))
    except ValueError:
        raise ApiError(400, "id: a whole number", "id") from None
    try:
        records = await _threaded(runs.read_records, folder)
        return _json(await _threaded(runs.evaluation_detail, records, eid))
    except runs.RunUnreadable as exc:
        raise ApiError(422, str(exc)) from None
    except KeyError:
        raise ApiError(404, f"id: the run has no evaluation {eid}", "id") from None


# ---- validation, watch, export ------------------------------------------------------------


async def validate_start(request: Request) -> Response:
    form = await _body(request, "validate")
    folder = _run_folder(request, form.get("run"))
    try:
        await _threaded(launch.validate, _root(request), folder, form)
    except launch.FormError as exc:
        raise ApiError(400, str(exc), exc.field) from None
    except launch.Busy as exc:
        raise ApiError(409, str(exc)) from None
    return _json({"run": _root(request).name_of(folder)}, 202)


async def watch_start(request: Request) -> Response:
    form = await _body(request, "watch")
    folder = _run_folder(request, form.get("run"))
    try:
        made = await _threaded(watch.start, _root(request), folder, form)
    except runs.RunUnreadable as exc:
        raise ApiError(422, str(exc)) from None
    except ValueError as exc:
        raise ApiError(400, str(exc), _field_of(str(exc), FORMS["watch"])) from None
    return _json(watch.state(_root(request), made), 202)


async def watch_list(request: Request) -> Response:
    folder = _run_folder(request, request.query_params.get("run"))
    return _json({"watches": await _threaded(watch.list_watches, _root(request), folder)})


async def export_policy(request: Request) -> Response:
    form = await _body(request, "export")
    folder = _run_folder(request, form.get("run"))
    try:
        made = await _threaded(export.export, _root(request), folder, form)
    except ValueError as exc:
        raise ApiError(400, str(exc), _field_of(str(exc), FORMS["export"])) from None
    return _json(made)


def _field_of(message: str, fields: dict[str, Any]) -> str | None:
    """The form field a refusal's message starts with (`rank: ...`), if it names one."""
    name = message.partition(":")[0]
    return name if name in fields else None


async def api_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, ApiError)
    return _json({"error": exc.message, "field": exc.field}, exc.status)


async def internal_error(request: Request, exc: Exception) -> Response:
    """A bug, not a bad request: the page shows one line; the server's log has the trace."""
    first = str(exc).splitlines()[0][:300] if str(exc) else ""
    return _json({"error": f"internal error: {type(exc).__name__}: {first}", "field": None}, 500)


def create_app(folder: Path, guard: Guard | None = None) -> Starlette:
    """The console over `folder` (the folder must exist), behind `guard` (default: a console
    listening on 127.0.0.1:8765 without a token, as `skilang serve` starts by default)."""
    guard = guard if guard is not None else Guard.for_address("127.0.0.1", 8765)
    app = Starlette(
        routes=[
            Route("/", index),
            Route("/static/{name}", page_file),
            Route("/files", served_file),
            Route("/api/tasks", tasks),
            Route("/api/task", task),
            Route("/api/runs", run_list),
            Route("/api/runs", run_start, methods=["POST"]),
            Route("/api/run", run_view),
            Route("/api/run/events", run_events),
            Route("/api/run/resume", run_resume, methods=["POST"]),
            Route("/api/run/stop", run_stop, methods=["POST"]),
            Route("/api/evaluation", evaluation),
            Route("/api/validate", validate_start, methods=["POST"]),
            Route("/api/watch", watch_start, methods=["POST"]),
            Route("/api/watches", watch_list),
            Route("/api/export", export_policy, methods=["POST"]),
        ],
        exception_handlers={ApiError: api_error, Exception: internal_error},
        middleware=[Middleware(GuardMiddleware, guard=guard)],
    )
    app.state.root = Root(folder)
    app.state.guard = guard
    return app

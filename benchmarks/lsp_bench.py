"""Per-keystroke latency of the language server's diagnostics, against baselines of the same run.

    python benchmarks/lsp_bench.py                    # 100 keystrokes on the largest task
    python benchmarks/lsp_bench.py --keys 300 --json out.json
    python benchmarks/lsp_bench.py --client nvim      # typed in headless Neovim instead

The document is the largest `.sk` in `tasks/` (by bytes), opened from its own path (so `use`
resolves as in an editor; nothing is written). `skilang lsp` runs as a subprocess. Each
keystroke types one character at the end of the task's first line (a comment, so every
version is a valid task and is checked in full) and is sent as an editor sends it: an
incremental `textDocument/didChange` of one character, the next version number. The latency
of a keystroke is the time (ms, wall clock) from writing that `didChange` to reading the
`publishDiagnostics` the server sends for that version; the next keystroke follows it.

With `--client nvim`, Neovim (headless, `tests/nvim/bench.lua`) types the characters into the
buffer (`nvim_buf_set_text`) and its own LSP client sends the changes; the latency is from the
buffer edit to Neovim's handler receiving that version's diagnostics, so Neovim's change
tracking and message decoding count too. Neovim's own wait before it sends a change
(`debounce_text_changes`, 150 ms by default, skipped when the last send was longer ago) is
the editor's and not the server's, so it is 0 here unless `--nvim-debounce MS` says otherwise.

Baselines, measured in the same run on the same text:

- `check_file`: the compiler's check of the text, in process, with the collector off as the
  server runs it (the floor: the server can publish no sooner than it has checked);
- `analyse + publish`: `analyse` (check and symbol index) plus building the diagnostics to
  publish (`publications`), in process: the server's work per keystroke without the protocol;
- `round trip`: the server's answer to a no-op request (a hover on a blank line, answered
  `null`) over the same pipe: the protocol's cost without a check.

Medians and 90th percentiles in milliseconds. Target (docs/editors.md): a median latency under
50 ms.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import queue
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from skilang.frontend import check_file
from skilang.lsp import analyse, publications

ROOT = Path(__file__).resolve().parent.parent
TARGET_MS = 50.0


def largest_task() -> Path:
    """The biggest example task (bytes)."""
    return max(sorted((ROOT / "tasks").glob("*.sk")), key=lambda p: p.stat().st_size)


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def summary(values: list[float]) -> dict[str, float]:
    """Median, 90th percentile, min and max of samples (ms)."""
    return {
        "median_ms": statistics.median(values),
        "p90_ms": _percentile(values, 0.9),
        "min_ms": min(values),
        "max_ms": max(values),
        "n": len(values),
    }


class Server:
    """`skilang lsp` as a subprocess; a reader thread stamps every message on arrival."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "skilang.cli", "lsp"],
            cwd=ROOT,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
        )
        self.inbox: queue.Queue[tuple[float, dict[str, Any]]] = queue.Queue()
        self._id = 0
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        out = self.proc.stdout
        assert out is not None
        while True:
            length = 0
            while (line := out.readline()) not in (b"\r\n", b"\n"):
                if not line:
                    return
                name, _, value = line.decode("ascii").partition(":")
                if name.strip().lower() == "content-length":
                    length = int(value)
            body = out.read(length)
            self.inbox.put((time.perf_counter(), json.loads(body)))

    def send(self, message: dict[str, Any]) -> float:
        """Writes one message; the time just before the write (perf_counter seconds)."""
        body = json.dumps({"jsonrpc": "2.0", **message}).encode()
        assert self.proc.stdin is not None
        start = time.perf_counter()
        self.proc.stdin.write(b"Content-Length: %d\r\n\r\n%b" % (len(body), body))
        self.proc.stdin.flush()
        return start

    def wait(self, match: Any, timeout: float = 60) -> tuple[float, dict[str, Any]]:
        deadline = time.monotonic() + timeout
        while True:
            stamp, message = self.inbox.get(timeout=max(deadline - time.monotonic(), 0.001))
            if match(message):
                return stamp, message

    def request(self, method: str, params: Any) -> tuple[float, dict[str, Any]]:
        """Sends a request; (seconds from the write to the reply, the reply)."""
        self._id += 1
        rid = self._id
        start = self.send({"id": rid, "method": method, "params": params})
        stamp, reply = self.wait(lambda m: m.get("id") == rid and "method" not in m)
        return stamp - start, reply

    def close(self) -> None:
        try:
            self.request("shutdown", None)
            self.send({"method": "exit"})
            self.proc.wait(timeout=10)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()


def _published(uri: str, version: int | None) -> Any:
    def match(m: dict[str, Any]) -> bool:
        if m.get("method") != "textDocument/publishDiagnostics" or m["params"]["uri"] != uri:
            return False
        # a server that sends no version: the next publication for the document
        return version is None or m["params"].get("version") in (None, version)

    return match


def lsp_keystrokes(path: Path, keys: int, warmup: int) -> dict[str, Any]:
    """Types `warmup + keys` characters over the protocol; the latencies of the last `keys`."""
    text = path.read_text()
    uri = path.resolve().as_uri()
    line0 = text.split("\n", 1)[0]
    server = Server()
    try:
        server.request(
            "initialize",
            {
                "processId": os.getpid(),
                "rootUri": ROOT.as_uri(),
                "capabilities": {"general": {"positionEncodings": ["utf-16"]}},
            },
        )
        server.send({"method": "initialized", "params": {}})
        server.send(
            {
                "method": "textDocument/didOpen",
                "params": {
                    "textDocument": {
                        "uri": uri,
                        "languageId": "skilang",
                        "version": 1,
                        "text": text,
                    }
                },
            }
        )
        _, first = server.wait(_published(uri, 1))
        if first["params"]["diagnostics"]:
            raise SystemExit(f"error: {path} has diagnostics; the benchmark needs a clean task")
        latencies: list[float] = []
        versions: list[bool] = []
        column = len(line0.encode("utf-16-le")) // 2
        for i in range(warmup + keys):
            version = i + 2
            start = server.send(
                {
                    "method": "textDocument/didChange",
                    "params": {
                        "textDocument": {"uri": uri, "version": version},
                        "contentChanges": [
                            {
                                "range": {
                                    "start": {"line": 0, "character": column},
                                    "end": {"line": 0, "character": column},
                                },
                                "text": "x",
                            }
                        ],
                    },
                }
            )
            column += 1
            stamp, message = server.wait(_published(uri, version))
            if i >= warmup:
                latencies.append((stamp - start) * 1000)
                versions.append(message["params"].get("version") == version)
        # the protocol without a check: a hover on the blank line after the header comment
        blank = next(n for n, s in enumerate(text.split("\n")) if not s.strip())
        trips = [
            server.request(
                "textDocument/hover",
                {"textDocument": {"uri": uri}, "position": {"line": blank, "character": 0}},
            )[0]
            * 1000
            for _ in range(keys)
        ]
    finally:
        server.close()
    final = text.replace(line0, line0 + "x" * (warmup + keys), 1)
    return {
        "latency": summary(latencies),
        "round_trip": summary(trips),
        "versioned": all(versions),
        "final_text": final,
    }


def nvim_argv(nvim: str, script: Path) -> list[str]:
    """Headless Neovim with tests/nvim/init.lua (no swap file, no shada) running `script`."""
    init = ROOT / "tests" / "nvim" / "init.lua"
    return [nvim, "--headless", "-n", "-i", "NONE", "-u", str(init), "-c", f"luafile {script}"]


def nvim_keystrokes(path: Path, keys: int, warmup: int, debounce_ms: int = 0) -> dict[str, Any]:
    """Types the characters in headless Neovim (tests/nvim/bench.lua); its latencies (ms)."""
    nvim = shutil.which("nvim")
    if nvim is None:
        raise SystemExit("error: nvim is not on the PATH (apt-get install neovim)")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.json"
        env = {
            **os.environ,
            "SKILANG_NVIM_CMD": json.dumps([sys.executable, "-m", "skilang.cli", "lsp"]),
            "SKILANG_NVIM_FILE": str(path.resolve()),
            "SKILANG_NVIM_OUT": str(out),
            "SKILANG_NVIM_KEYS": str(warmup + keys),
            "SKILANG_NVIM_DEBOUNCE_MS": str(debounce_ms),
        }
        subprocess.run(
            nvim_argv(nvim, ROOT / "tests" / "nvim" / "bench.lua"),
            cwd=ROOT,
            env=env,
            check=False,
            timeout=600,
            stdin=subprocess.DEVNULL,
        )
        if not out.exists():
            raise SystemExit("error: Neovim wrote no results (run it by hand to see why)")
        result = json.loads(out.read_text())
    if result.get("error"):
        raise SystemExit(f"error: Neovim: {result['error']}")
    latencies = [float(x) for x in result["latencies_ms"][warmup:]]
    line0 = path.read_text().split("\n", 1)[0]
    final = path.read_text().replace(line0, line0 + "x" * (warmup + keys), 1)
    return {
        "latency": summary(latencies),
        "versioned": bool(result.get("versioned")),
        "nvim": result.get("nvim"),
        "final_text": final,
    }


def in_process(path: Path, text: str, runs: int) -> dict[str, Any]:
    """`check_file`, and `analyse` plus `publications`, of `text` as `path` (ms)."""
    uri = path.resolve().as_uri()
    check: list[float] = []
    work: list[float] = []
    enabled = gc.isenabled()
    gc.disable()  # as the server's checks run
    try:
        for _ in range(runs):
            start = time.perf_counter()
            check_file(str(path), text)
            check.append((time.perf_counter() - start) * 1000)
            start = time.perf_counter()
            publications(analyse(str(path), text), uri, "utf-16")
            work.append((time.perf_counter() - start) * 1000)
    finally:
        if enabled:
            gc.enable()
    return {"check_file": summary(check), "analyse_publish": summary(work)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--keys", type=int, default=100, help="keystrokes measured (100)")
    parser.add_argument("--warmup", type=int, default=5, help="keystrokes not counted (5)")
    parser.add_argument("--client", choices=("lsp", "nvim"), default="lsp")
    parser.add_argument(
        "--nvim-debounce", type=int, default=0, metavar="MS", help="Neovim's change debounce (0)"
    )
    parser.add_argument("--task", type=Path, help="the document (default: the largest task)")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args(argv)
    if args.keys < 1 or args.warmup < 0:
        parser.error("--keys must be >= 1 and --warmup >= 0")
    path = args.task or largest_task()
    if not path.is_file():
        print(f"error: no such task file: {path}", file=sys.stderr)
        return 1
    if args.client == "lsp":
        typed = lsp_keystrokes(path, args.keys, args.warmup)
    else:
        typed = nvim_keystrokes(path, args.keys, args.warmup, args.nvim_debounce)
    base = in_process(path, typed.pop("final_text"), args.keys)
    figures = {
        "task": str(path.relative_to(ROOT)) if path.resolve().is_relative_to(ROOT) else str(path),
        "bytes": path.stat().st_size,
        "client": args.client,
        "keys": args.keys,
        **typed,
        **base,
        "target_median_ms": TARGET_MS,
    }
    rows = [("keystroke -> publishDiagnostics", figures["latency"])]
    if "round_trip" in figures:
        rows.append(("round trip of a no-op request", figures["round_trip"]))
    rows += [
        ("check_file in process", figures["check_file"]),
        ("analyse + publications in process", figures["analyse_publish"]),
    ]
    client = f"Neovim {typed['nvim']}" if args.client == "nvim" else "protocol client"
    print(f"{figures['task']} ({figures['bytes']} bytes), {args.keys} keystrokes, {client}")
    print(f"{'':36} {'median':>8} {'p90':>8} {'min':>8} {'max':>8}  (ms)")
    for name, s in rows:
        print(
            f"{name:36} {s['median_ms']:8.1f} {s['p90_ms']:8.1f} {s['min_ms']:8.1f} "
            f"{s['max_ms']:8.1f}"
        )
    if not figures["versioned"]:
        print("note: the server's diagnostics named no version (or not the one typed)")
    verdict = "meets" if figures["latency"]["median_ms"] < TARGET_MS else "MISSES"
    print(f"median {figures['latency']['median_ms']:.1f} ms {verdict} the {TARGET_MS:g} ms target")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""How fast the console's Pareto-front view becomes interactive, measured in Chromium.

    python benchmarks/console_bench.py --run RUN_DIR [--repeat 5] [--scale 10000]

Serves a folder holding the run (a copy: RUN_DIR stays untouched) with `skilang serve`, opens
the run's front view in headless Chromium (Selenium, chromedriver) and reads, in the page,
the time from navigation start to the moment the front plot is drawn with its click handler
bound (`window.__frontReadyAt`, performance.now()). The baseline, measured in the same run
and browser: a bare page that loads the same plotly.min.js from the same server and draws the
same number of points in one Plotly.newPlot call (no server reading, no front, no console
code). Prints best-of-`--repeat` times, their ratio, and the same for a run of `--scale`
evaluations: RUN_DIR's evaluations repeated under new ids (a rendering load, not a learning
result; stated in the output).
"""

from __future__ import annotations

import argparse
import csv
import functools
import http.server
import io
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

BARE = """<!doctype html><html><head><script src="{plotly}"></script></head>
<body><div id="p" style="width:700px;height:420px"></div><script>
const n = {n}; const x = [], y = [];
for (let i = 0; i < n; i++) {{ x.push(Math.random()); y.push(Math.random()); }}
Plotly.newPlot("p", [{{type: n > 3000 ? "scattergl" : "scatter", mode: "markers", x, y}}]).then(
  () => {{ window.__frontReadyAt = performance.now(); }});
</script></body></html>"""


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: Any) -> None:
        pass


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _scaled(run: Path, out: Path, total: int) -> int:
    """A copy of `run` whose evaluations.csv repeats the recorded rows under new ids up to
    `total` rows; returns the row count."""
    shutil.copytree(run, out, ignore=shutil.ignore_patterns("run.lock", "watch", "exports"))
    text = (run / "evaluations.csv").read_text()
    reader = list(csv.reader(io.StringIO(text)))
    header, rows = reader[0], reader[1:]
    buffer = io.StringIO()
    w = csv.writer(buffer, lineterminator="\n")
    w.writerow(header)
    for k in range(total):
        row = list(rows[k % len(rows)])
        row[0] = str(k)
        w.writerow(row)
    (out / "evaluations.csv").write_text(buffer.getvalue())
    doc = json.loads((out / "run.json").read_text())
    doc["evaluations"], doc["recorded"] = total, total
    (out / "run.json").write_text(json.dumps(doc, indent=2))
    return total


def _open(driver: Any, url: str) -> float:
    driver.get("about:blank")
    driver.get(url)
    deadline = time.time() + 120
    while time.time() < deadline:
        at = driver.execute_script("return window.__frontReadyAt || null")
        if at:
            return float(at) / 1000.0
        time.sleep(0.02)
    raise RuntimeError(f"{url}: the plot never became ready")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, required=True, help="a learning run directory")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scale", type=int, default=10_000, help="evaluations of the load test")
    args = ap.parse_args()
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    chromium, driver_path = shutil.which("chromium"), shutil.which("chromedriver")
    if chromium is None or driver_path is None:
        print("needs Debian's chromium and chromium-driver", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        served = Path(tmp)
        shutil.copytree(args.run, served / "run", ignore=shutil.ignore_patterns("run.lock"))
        big = _scaled(args.run, served / "big", args.scale)
        rows = (args.run / "evaluations.csv").read_text().count("\n") - 1
        port = _port()
        server = subprocess.Popen(
            [sys.executable, "-m", "skilang", "serve", str(served), "--port", str(port)],
            stderr=subprocess.DEVNULL,
        )
        options = Options()
        for flag in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
                     "--window-size=1500,1000", "--enable-unsafe-swiftshader"):  # fmt: skip
            options.add_argument(flag)
        options.binary_location = chromium
        driver = webdriver.Chrome(service=Service(driver_path), options=options)
        # the baseline page comes from a plain static server (the console serves no HTML
        # from the folder), its Plotly from the console
        bare_dir = Path(tmp) / "bare"
        bare_dir.mkdir()
        handler = functools.partial(_Quiet, directory=bare_dir)
        static = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
        threading.Thread(target=static.serve_forever, daemon=True).start()
        bare_url = f"http://127.0.0.1:{static.server_address[1]}/"
        try:
            base = f"http://127.0.0.1:{port}/"
            for _ in range(100):
                with socket.socket() as s:
                    if s.connect_ex(("127.0.0.1", port)) == 0:
                        break
                time.sleep(0.1)
            results = {}
            for label, name, n in (("run", "run", rows), (f"{big} evaluations", "big", big)):
                (bare_dir / f"bare-{n}.html").write_text(
                    BARE.format(n=n, plotly=f"{base}static/plotly.min.js")
                )
                ours, bare = [], []
                for _ in range(args.repeat):
                    ours.append(_open(driver, f"{base}#/run/{name}::front"))
                    bare.append(_open(driver, f"{bare_url}bare-{n}.html"))
                results[label] = (n, min(ours), min(bare))
        finally:
            driver.quit()
            static.shutdown()
            server.terminate()
            server.wait(10)
    print(f"front view interactive after (best of {args.repeat}, headless Chromium):")
    for label, (n, ours, bare) in results.items():
        print(
            f"  {label:<22} {n:>6} points: console {ours:6.3f} s, bare Plotly page "
            f"{bare:6.3f} s, ratio {ours / bare:5.2f}"
        )
    print(f"  (the {big}-evaluation run repeats the run's {rows} evaluations under new ids)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

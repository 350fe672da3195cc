"""Screenshots of Rerun recordings as a person first sees them: the web viewer in headless Chromium.

A check to run by hand (not in CI: each case takes one to three minutes on 2 cores), after a
change to the recordings. It serves the .rrd over plain HTTP on localhost next to Rerun's web
viewer (``rerun.serve_web_viewer``), opens it in headless Chromium with software WebGL, drives
the viewer over the DevTools protocol (pause, type a time into the time panel's time field,
optionally hover a point), and saves a PNG of the default layout per time::

    python tools/rerun_screenshots.py                      # the 2D and 3D cases of docs/rerun.md
    python tools/rerun_screenshots.py --cases 3d           # one of them
    python tools/rerun_screenshots.py --rrd mine.rrd --times 5,20 --name mine --out /tmp/shots

The cases (``--cases``) make their recordings first: ``2d`` is ``taichinav view
results/default.h5`` (made by ``taichinav run`` if missing), ``3d`` runs a small crossing in
the analytic 3D wake (``taichinav wake analytic karman3d``), ``swarm`` 30,000 swimmers in the
default 2D wake (about 10 minutes), ``reach`` views a reachability map (``--reach RESULTS``,
default the quick 2D map of ``taichinav reach experiments/reach_target.toml --quick --dims
2``, made in ``--work`` if missing). Recordings and runs go to ``--work`` (a temporary
folder by default; pass one to reuse them). PNGs go to ``--out`` (default docs/figures) as
``rerun_<case>_t<time>.png``, scaled to ``--width`` and palette-quantized so that each stays
under 300 KB.

Needs Chromium (``apt-get install -y chromium``) and ``websocket-client`` (``pip install
websocket-client``). Everything heavy runs at ``nice -n 19``.
"""

from __future__ import annotations

import argparse
import base64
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
import urllib.parse
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader",
                  "--enable-unsafe-swiftshader", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run",
                  "--remote-allow-origins=*", "--hide-scrollbars", "--mute-audio"]
WINDOW = (1600, 1000)
#: where the time field sits in a 1600 x 1000 window: the right end of the collapsed time
#: panel's one row (find_time_bar finds that row's height)
TIME_FIELD = (1520, 986)
PLAY_BLUE = (24, 106, 221)  # the play button's colour while the viewer plays


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _CorsHandler(http.server.SimpleHTTPRequestHandler):
    def end_headers(self):
        self.send_header("Access-Control-Allow-Origin", "*")
        super().end_headers()

    def log_message(self, *args):
        pass


def serve_folder(folder: Path) -> int:
    """Serve a folder over HTTP on localhost (a daemon thread); return the port."""
    srv = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(_CorsHandler, directory=str(folder)))
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv.server_address[1]


class Browser:
    """Headless Chromium driven over the DevTools protocol (one page)."""

    def __init__(self, size=WINDOW, chromium: str | None = None):
        import websocket

        exe = chromium or shutil.which("chromium") or shutil.which("chromium-browser")
        if exe is None:
            sys.exit("no chromium on PATH (apt-get install -y chromium)")
        self.profile = tempfile.mkdtemp(prefix="rerun-shots-")
        self.size = size
        self.verbose = False
        port = free_port()
        self.proc = subprocess.Popen(
            ["nice", "-n", "19", exe, *CHROMIUM_FLAGS, f"--user-data-dir={self.profile}",
             f"--remote-debugging-port={port}", f"--window-size={size[0]},{size[1]}",
             "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        tabs = None
        for _ in range(150):
            try:
                tabs = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list"))
                break
            except OSError:
                time.sleep(0.2)
        if not tabs:
            self.close()
            sys.exit("chromium did not open its DevTools port")
        page = next(t for t in tabs if t["type"] == "page")
        self.ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=900,
                                              suppress_origin=True)
        self._id = 0
        self.call("Emulation.setDeviceMetricsOverride", width=size[0], height=size[1],
                  deviceScaleFactor=1, mobile=False)

    def call(self, method: str, **params):
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def screenshot(self) -> bytes:
        t0 = time.time()
        png = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        if self.verbose:
            print(f"  screenshot in {time.time() - t0:.1f} s", flush=True)
        return png

    def move(self, x, y):
        self.call("Input.dispatchMouseEvent", type="mouseMoved", x=x, y=y)

    def click(self, x, y):
        self.move(x, y)
        time.sleep(0.5)
        for kind in ("mousePressed", "mouseReleased"):  # one quick click (egui: < 0.8 s)
            self.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left",
                      clickCount=1)

    def key(self, key: str, code: str, vk: int, modifiers: int = 0):
        for kind in ("rawKeyDown", "keyUp"):
            self.call("Input.dispatchKeyEvent", type=kind, key=key, code=code,
                      windowsVirtualKeyCode=vk, modifiers=modifiers)

    def type(self, text: str):
        self.call("Input.insertText", text=text)

    def settle(self, timeout: float = 90.0, every: float = 3.0) -> bytes:
        """Wait until two screenshots in a row are the same (the viewer stopped drawing
        anything new); return the last one."""
        last = self.screenshot()
        t0 = time.time()
        while time.time() - t0 < timeout:
            time.sleep(every)
            png = self.screenshot()
            if png == last:
                return png
            last = png
        return last

    def close(self):
        try:
            self.proc.terminate()
            self.proc.wait(timeout=10)
        except Exception:
            self.proc.kill()
        shutil.rmtree(self.profile, ignore_errors=True)


def find_time_bar(png: bytes) -> int | None:
    """y of the time panel's control row: where the (blue, playing) play button is."""
    import numpy as np
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    col = a[a.shape[0] // 2:, 20:32]
    hit = np.all(np.abs(col - np.array(PLAY_BLUE)) < 12, axis=-1).any(axis=1)
    ys = np.flatnonzero(hit)
    return int(a.shape[0] // 2 + np.median(ys)) if len(ys) else None


def save_png(png: bytes, path: Path, width: int, max_bytes: int = 300_000):
    """Scale to `width` and quantize to a palette until the file is under max_bytes."""
    from PIL import Image

    im = Image.open(io.BytesIO(png)).convert("RGB")
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        h = round(im.height * width / im.width)
        small = im.resize((width, h), Image.LANCZOS) if width != im.width else im
        for colors in (256, 128, 64):
            # octree keeps the small patches of status colour that median cut merges away
            q = small.quantize(colors=colors, method=Image.Quantize.FASTOCTREE, dither=0)
            buf = io.BytesIO()
            q.save(buf, "PNG", optimize=True)
            if buf.tell() <= max_bytes:
                path.write_bytes(buf.getvalue())
                return buf.tell()
        width = int(width * 0.85)


def shoot(rrd: Path, times: list[float], out: Path, name: str, width: int = 1280,
          load_wait: float = 40.0, hover: tuple | None = None, raw: bool = False) -> list[Path]:
    """PNGs of `rrd` in the web viewer's default layout at each time (in the units of the
    recording's active timeline: D/U, which the viewer prints as seconds)."""
    import rerun as rr

    rrd = Path(rrd).resolve()
    data_port = serve_folder(rrd.parent)
    web_port = free_port()
    rr.serve_web_viewer(web_port=web_port, open_browser=False)
    data = f"http://127.0.0.1:{data_port}/{urllib.parse.quote(rrd.name)}"
    url = f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(data, safe='')}"
    b = Browser()
    written = []
    try:
        b.call("Page.navigate", url=url)
        time.sleep(load_wait)  # the wasm viewer and the recording load; the viewer starts playing
        y = find_time_bar(b.screenshot()) or TIME_FIELD[1]
        b.key(" ", "Space", 32)  # pause
        for t in times:
            b.click(TIME_FIELD[0], y)
            time.sleep(1.0)
            b.key("a", "KeyA", 65, modifiers=2)  # ctrl+a: replace the field's text
            b.type(f"{t:g}s")
            time.sleep(0.5)
            b.key("Enter", "Enter", 13)
            b.move(*(hover or (WINDOW[0] - 2, WINDOW[1] // 2)))  # away from the views
            png = b.settle()
            path = out / f"rerun_{name}_t{t:g}.png"
            size = save_png(png, path, width)
            if raw:  # the screenshot as taken, for a closer look
                path.with_name(path.stem + "_raw.png").write_bytes(png)
            print(f"wrote {path} ({size / 1e3:.0f} KB)", flush=True)
            written.append(path)
    finally:
        b.close()
    return written


# ---- the cases of docs/rerun.md ----------------------------------------------------------------

def _taichinav(*args):
    exe = ROOT / ".venv" / "bin" / "taichinav"
    cmd = [str(exe) if exe.exists() else "taichinav", *map(str, args)]
    print("+", " ".join(cmd), flush=True)
    subprocess.run(["nice", "-n", "19", *cmd], check=True, cwd=ROOT)


def case_2d(work: Path) -> Path:
    results = ROOT / "results" / "default.h5"
    if not results.exists():
        _taichinav("run")
    rrd = work / "default2d.rrd"
    _taichinav("view", results, "--rrd", rrd)
    return rrd


CONFIG_3D = """name = "rerun_shots_3d"
[wake]
source = "file"
path = "{wake}"
dim = 3
[swimmer]
max_time = 20.0
[controller]
samples = 64
[scenarios]
count = 40
phases = 2
[run]
output = "{out}"
"""


def case_3d(work: Path) -> Path:
    wake = work / "karman3d.h5"
    if not wake.exists():
        _taichinav("wake", "analytic", "karman3d", "--out", wake)
    results = work / "crossing3d.h5"
    if not results.exists():
        cfg = work / "crossing3d.toml"
        cfg.write_text(CONFIG_3D.format(wake=wake, out=results))
        _taichinav("run", cfg, "--quiet")
    rrd = work / "crossing3d.rrd"
    _taichinav("view", results, "--rrd", rrd, "--mesh-step", "2")
    return rrd


CONFIG_SWARM = """name = "rerun_shots_swarm"
[swimmer]
max_time = 20.0
[controller]
samples = 32
[scenarios]
count = 6000
phases = 5
[run]
output = "{out}"
"""


def case_swarm(work: Path) -> Path:
    """30,000 swimmers in the default 2D wake (cheap controller settings: about 10 minutes on
    2 cores), all of them drawn."""
    results = work / "swarm30k.h5"
    if not results.exists():
        cfg = work / "swarm30k.toml"
        cfg.write_text(CONFIG_SWARM.format(out=results))
        _taichinav("run", cfg, "--quiet")
    rrd = work / "swarm30k.rrd"
    _taichinav("view", results, "--rrd", rrd, "--max-swimmers", "30000")
    return rrd


def case_reach(work: Path, results: Path) -> Path:
    if not results.exists():
        _taichinav("reach", ROOT / "experiments" / "reach_target.toml", "--quick", "--dims", "2",
                   "--out", work, "--quiet")
        results = work / "reach_target-quick" / "reach_2d.h5"
    rrd = work / "reach.rrd"
    _taichinav("view", results, "--rrd", rrd)
    return rrd


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="2d,3d",
                    help="comma-separated: 2d, 3d, swarm (30,000 swimmers), reach")
    ap.add_argument("--rrd", help="screenshot this recording instead of the cases")
    ap.add_argument("--name", default="custom", help="PNG name stem with --rrd")
    ap.add_argument("--times", default=None, help="comma-separated times, D/U (with --rrd)")
    ap.add_argument("--reach", default="results/reach_target-quick/reach_2d.h5",
                    help="the reachability results file of the reach case")
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures"), help="PNG folder")
    ap.add_argument("--work", default=None, help="folder for recordings (default: a temp one)")
    ap.add_argument("--width", type=int, default=1280, help="PNG width in pixels")
    ap.add_argument("--load-wait", type=float, default=40.0,
                    help="seconds for the viewer to load before the first picture")
    ap.add_argument("--raw", action="store_true",
                    help="also keep each screenshot unscaled and unquantized (*_raw.png)")
    ap.add_argument("--hover", default=None, metavar="X,Y",
                    help="keep the mouse over this window pixel (shows a hover tooltip)")
    args = ap.parse_args(argv)
    work = Path(args.work or tempfile.mkdtemp(prefix="rerun-cases-"))
    work.mkdir(parents=True, exist_ok=True)
    out = Path(args.out)
    hover = tuple(float(v) for v in args.hover.split(",")) if args.hover else None
    if args.rrd:
        times = [float(t) for t in (args.times or "0").split(",")]
        shoot(Path(args.rrd), times, out, args.name, args.width, args.load_wait, hover, args.raw)
        return 0
    cases = {"2d": (lambda: case_2d(work), [8.0, 30.0]),
             "3d": (lambda: case_3d(work), [4.0, 14.0]),
             "swarm": (lambda: case_swarm(work), [6.0]),
             "reach": (lambda: case_reach(work, ROOT / args.reach), [0.0])}
    for name in args.cases.split(","):
        make, times = cases[name]
        if args.times:
            times = [float(t) for t in args.times.split(",")]
        shoot(make(), times, out, name, args.width, args.load_wait, hover, args.raw)
    return 0


if __name__ == "__main__":
    sys.exit(main())

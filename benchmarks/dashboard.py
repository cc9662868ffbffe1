"""Benchmark of the live dashboard: update rate, slider-to-screen latency, memory.

For each scenario (number of sessions x speed) a fresh dashboard server runs in its own
process; headless protocol clients (:class:`tests.support.dashboard_probe.ProbeClient`, one per session)
run here, so they do not share the server's interpreter. Measured:

* update rate: readout updates each client receives per second (one per frame sent),
  and the simulation's achieved speed from the readout's clock;
* slider latency over the websocket: from sending a W4 slider change to receiving the
  first frame whose readout shows the new W4 in effect (server applies it at the next
  controller step, then draws); every client does this repeatedly while all run;
* browser latency (chromium, optional): in the page, from the slider's keydown to the
  next animation frame after the readout shows the new W4 (one extra tab beside the
  protocol clients); then again with the WebGL canvas hidden, which shows how much of
  it is software rendering (this machine has no GPU: chromium draws with SwiftShader);
* server memory: resident set growth per session (psutil), and server CPU load.

Writes ``benchmarks/results/dashboard.json`` and prints a table. Targets: >= 30
updates/s, <= 200 ms latency, real time, with 10 sessions; <= 50 MB per session.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.support.dashboard_probe import ProbeClient, launch_chromium  # noqa: E402
from web.controls import W1_SLIDER, W4_SLIDER  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "dashboard.json"
SERVER_CODE = """
import sys
from web.app import start_dashboard
d = start_dashboard("127.0.0.1", 0, None, max_sessions=64)
print("PORT", d.port, flush=True)
sys.stdin.readline()
d.stop()
"""
_T_RE = re.compile(r"\*\*t\*\*\s+([0-9.]+) s")
_TUNING_RE = re.compile(r"\*\*in effect:\*\* (.*), \w+ plant")


class Watcher:
    """Follows one client's readout: frame count, simulation clock, tuning in effect."""

    def __init__(self):
        self.lock = threading.Lock()
        self.updates: list[tuple[float, float]] = []   # (received, simulated t)
        self.behind = 0
        self.statuses = 0
        self.tuning_text = None
        self.tuning_seen_at = None

    def __call__(self, message, received):
        kind = message.get("type")
        if kind == "GuiMarkdownMessage":
            text = message["props"].get("_markdown", "")
        elif kind == "GuiUpdateMessage" and "_markdown" in message.get("updates", {}):
            text = message["updates"]["_markdown"]
        else:
            return
        with self.lock:
            if "**in effect:**" in text:
                t = _T_RE.search(text)
                if t:
                    self.updates.append((received, float(t.group(1))))
                tuning = _TUNING_RE.search(text)
                if tuning and tuning.group(1) != self.tuning_text:
                    self.tuning_text = tuning.group(1)
                    self.tuning_seen_at = received
            elif text.startswith("real time") or "BEHIND" in text or text == "paused":
                self.statuses += 1
                self.behind += "BEHIND" in text


def start_server():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", SERVER_CODE], cwd=ROOT, env=env,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    for line in proc.stdout:
        if line.startswith("PORT"):
            # Keep reading what it prints, so that a full pipe never blocks the server.
            threading.Thread(target=proc.stdout.read, daemon=True).start()
            return proc, int(line.split()[1])
    raise RuntimeError("dashboard server did not start")


def stop_server(proc):
    try:
        proc.stdin.write("\n")
        proc.stdin.flush()
        proc.wait(timeout=30)
    except (subprocess.TimeoutExpired, BrokenPipeError):
        proc.kill()
        proc.wait()


# The live knob each controller's latency is measured with: slider label, positions,
# and the readout text that shows a position in effect.
KNOBS = {
    "PID+FSA": ("W4 (log10)", [round(0.1 * k, 1) for k in range(40)],
                lambda pos: f"W4 {W4_SLIDER.value(pos):.3g} N/J"),
    "MPC1": ("W1 (log10)", [round(-6.0 + 0.1 * k, 1) for k in range(50)],
             lambda pos: f"W1 {W1_SLIDER.value(pos):.3g} 1/J"),
    "MPC2": ("delta (mm)", [0.5 * k for k in range(1, 40)],
             lambda pos: f"delta {pos * 1e-3 * 1e3:g} mm"),
}


def measure_latency(probe: ProbeClient, watcher: Watcher, knob: str, changes: int,
                    rng) -> list[float]:
    """Move the controller's knob ``changes`` times; each time, wait for the readout to
    show the new value in effect."""
    label, positions, text = KNOBS[knob]
    out = []
    for k in range(changes):
        pos = positions[int(k * 7 + rng.integers(0, len(positions))) % len(positions)]
        want = text(pos)
        if watcher.tuning_text is not None and want in watcher.tuning_text:
            continue
        sent = probe.set_value(label, pos)
        end = time.perf_counter() + 5.0
        while time.perf_counter() < end:
            with watcher.lock:
                if watcher.tuning_text and want in watcher.tuning_text \
                        and watcher.tuning_seen_at >= sent:
                    out.append(watcher.tuning_seen_at - sent)
                    break
            time.sleep(0.002)
        time.sleep(rng.uniform(0.2, 0.5))
    return out


BROWSER_JS = """
async ([target]) => {
  const thumb = document.querySelector('[role="slider"][aria-valuemin="-1"][aria-valuemax="4"]');
  thumb.focus();
  return await new Promise((resolve) => {
    let t0 = 0;
    const obs = new MutationObserver((records) => {
      for (const r of records) {
        if ((r.target.textContent || "").includes(target)) {
          obs.disconnect();
          requestAnimationFrame(() => resolve(performance.now() - t0));
          return;
        }
      }
    });
    obs.observe(document.body, {subtree: true, childList: true, characterData: true});
    t0 = performance.now();
    thumb.dispatchEvent(new KeyboardEvent("keydown", {key: "ArrowRight", bubbles: true}));
    setTimeout(() => resolve(-1), 10000);
  });
}
"""


def browser_latency(port: int, changes: int, screenshot: Path | None,
                    viewport: tuple[int, int]) -> dict[bool, list[float]]:
    """Slider keydown to painted readout, measured inside a chromium tab, with the 3D
    canvas drawn (False) and hidden (True)."""
    from playwright.sync_api import sync_playwright

    out = {False: [], True: []}
    with sync_playwright() as p:
        browser = launch_chromium(p)
        page = browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
        page.goto(f"http://127.0.0.1:{port}")
        page.wait_for_selector("canvas", timeout=60000)
        page.get_by_text("W4 (log10)").first.wait_for(timeout=60000)
        time.sleep(2.0)
        position = -1.0
        for hidden in (False, True):
            if hidden:  # diagnostic: the same with the WebGL canvas not drawn
                page.evaluate("document.querySelectorAll('canvas').forEach("
                              "c => c.style.visibility = 'hidden')")
                time.sleep(1.0)
            for _ in range(changes):
                position = round(position + 0.1, 1)
                ms = page.evaluate(BROWSER_JS, [KNOBS["PID+FSA"][2](position)])
                if ms >= 0:
                    out[hidden].append(ms / 1e3)
                time.sleep(0.3)
        browser.close()
    if screenshot is not None:
        take_screenshot(port, screenshot)
    return out


def take_screenshot(port: int, path: Path) -> None:
    """A 1400x900 view of a fresh tab, 12 s into the default trajectory."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = launch_chromium(p)
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.goto(f"http://127.0.0.1:{port}")
        page.wait_for_selector("canvas", timeout=60000)
        page.get_by_text("W4 (log10)").first.wait_for(timeout=60000)
        close = page.locator("button.mantine-Notification-closeButton")
        if close.count():
            close.first.click()
        time.sleep(12.0)
        page.screenshot(path=str(path))
        browser.close()


def run_scenario(n_sessions: int, speed: str, seconds: float, changes: int,
                 browser: bool, screenshot: Path | None,
                 viewport: tuple[int, int] = (1400, 900), plant: str = "ideal",
                 controller: str = "PID+FSA") -> dict:
    proc, port = start_server()
    server = psutil.Process(proc.pid)
    probes, watchers = [], []
    try:
        time.sleep(1.0)
        rss0 = server.memory_info().rss
        for _ in range(n_sessions):
            w = Watcher()
            probe = ProbeClient(f"ws://127.0.0.1:{port}", on_message=w)
            probe.wait_for_gui("Submit run", timeout_s=60)
            probes.append(probe)
            watchers.append(w)
        for probe in probes:
            if controller != "PID+FSA":
                probe.set_value("Controller", controller)
            if speed != "1x":
                probe.set_value("Speed", speed)
            if plant != "ideal":
                probe.set_value("Plant", plant)
        time.sleep(3.0)                                   # settle
        cpu0, wall0 = server.cpu_times(), time.perf_counter()
        marks = [len(w.updates) for w in watchers]
        behind0 = [(w.behind, w.statuses) for w in watchers]
        time.sleep(seconds)
        cpu1, wall1 = server.cpu_times(), time.perf_counter()
        rates, speeds, behind = [], [], []
        for w, m, (b0, s0) in zip(watchers, marks, behind0, strict=False):
            with w.lock:
                window = w.updates[m:]
                b, s = w.behind - b0, w.statuses - s0
            (r0, t0), (r1, t1) = window[0], window[-1]
            rates.append((len(window) - 1) / (r1 - r0))
            speeds.append((t1 - t0) / (r1 - r0))
            behind.append(b / max(s, 1))
        cpu_load = ((cpu1.user + cpu1.system) - (cpu0.user + cpu0.system)) / (wall1 - wall0)
        lat_lists = [None] * n_sessions

        def worker(i):
            lat_lists[i] = measure_latency(probes[i], watchers[i], controller, changes,
                                           np.random.default_rng(i))

        threads = [threading.Thread(target=worker, args=(i,)) for i in range(n_sessions)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        latencies = np.array([x for lst in lat_lists for x in lst])
        rss_n = server.memory_info().rss
        browser_lat = {False: [], True: []}
        if browser and controller == "PID+FSA" and shutil.which("chromium"):
            browser_lat = browser_latency(port, changes, screenshot, viewport)
        result = {
            "sessions": n_sessions, "speed": speed, "plant": plant, "controller": controller,
            "window_s": seconds,
            "updates_per_s": {"min": float(np.min(rates)), "median": float(np.median(rates)),
                              "max": float(np.max(rates))},
            "achieved_speed": {"min": float(np.min(speeds)),
                               "median": float(np.median(speeds))},
            "behind_fraction_max": float(np.max(behind)),
            "latency_ws_s": _stats(latencies),
            "latency_browser_s": _stats(np.array(browser_lat[False])),
            "latency_browser_canvas_hidden_s": _stats(np.array(browser_lat[True])),
            "browser_viewport": list(viewport) if browser_lat[False] else None,
            "server_cpu_cores": cpu_load,
            "server_rss_mb": {"idle": rss0 / 2**20, "loaded": rss_n / 2**20,
                              "per_session": (rss_n - rss0) / 2**20 / n_sessions},
        }
    finally:
        for probe in probes:
            probe.close()
        stop_server(proc)
    return result


def _stats(values: np.ndarray) -> dict:
    if values.size == 0:
        return {"n": 0}
    return {"n": int(values.size), "median": float(np.median(values)),
            "p95": float(np.percentile(values, 95)), "max": float(values.max()),
            "all": [round(float(v), 4) for v in values]}


def print_table(results: list[dict]) -> None:
    head = (f"{'sessions':>8} {'speed':>5} {'upd/s min':>9} {'med':>5} {'sim x':>6} "
            f"{'behind':>6} {'ws lat med':>10} {'p95':>6} {'max':>6} {'browser med':>11} "
            f"{'p95':>6} {'no-3D med':>9} {'MB/sess':>7} {'cpu':>5}")
    print(head)
    print("-" * len(head))
    for r in results:
        ws, br = r["latency_ws_s"], r["latency_browser_s"]
        hid = r["latency_browser_canvas_hidden_s"]

        def ms(d, k):
            return f"{d[k] * 1e3:.0f}ms" if d.get("n") else "-"

        print(f"{r['sessions']:>8} {r['speed']:>5} {r['updates_per_s']['min']:>9.1f} "
              f"{r['updates_per_s']['median']:>5.1f} {r['achieved_speed']['min']:>6.2f} "
              f"{r['behind_fraction_max']:>6.0%} {ms(ws, 'median'):>10} {ms(ws, 'p95'):>6} "
              f"{ms(ws, 'max'):>6} {ms(br, 'median'):>11} {ms(br, 'p95'):>6} "
              f"{ms(hid, 'median'):>9} "
              f"{r['server_rss_mb']['per_session']:>7.1f} {r['server_cpu_cores']:>5.2f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", default="1,10", help="comma list (default 1,10)")
    parser.add_argument("--speeds", default="1x", help="comma list of 0.25x..4x (default 1x)")
    parser.add_argument("--seconds", type=float, default=10.0, help="rate window per scenario")
    parser.add_argument("--changes", type=int, default=10, help="slider changes per client")
    parser.add_argument("--no-browser", action="store_true", help="skip the chromium part")
    parser.add_argument("--screenshot", type=Path, help="save a 1400x900 screenshot here")
    parser.add_argument("--viewport", default="1400x900", help="browser size WxH")
    parser.add_argument("--plant", choices=["ideal", "hydraulic"], default="ideal")
    parser.add_argument("--controller", choices=list(KNOBS), default="PID+FSA",
                        help="the browser part runs with PID+FSA only")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    results = []
    for speed in args.speeds.split(","):
        for n in (int(s) for s in args.sessions.split(",")):
            shot = args.screenshot if (n == 1 and speed == "1x") else None
            print(f"scenario: {n} session(s) at {speed}, {args.controller}, {args.plant} "
                  "plant ...", flush=True)
            viewport = tuple(int(v) for v in args.viewport.split("x"))
            results.append(run_scenario(n, speed, args.seconds, args.changes,
                                        not args.no_browser, shot, viewport, args.plant,
                                        args.controller))
    print_table(results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({
        "benchmark": "dashboard", "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                               time.gmtime()),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "platform": platform.platform()},
        "method": __doc__, "results": results}, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

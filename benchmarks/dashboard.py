"""Benchmark of the live dashboard: update rate, slider-to-screen latency, memory.

For each scenario (number of sessions x speed) a fresh dashboard server runs in its own
process; headless protocol clients
(:class:`tests.support.dashboard_probe.ProbeClient`, one per session) run here, so
they do not share the server's interpreter. Measured:

* update rate: readout updates each client receives per second (one per frame sent),
  and the simulation's achieved speed from the readout's clock;
* slider latency over the websocket: from sending a W4 slider change to receiving the
  first frame whose readout shows the new W4 in effect (server applies it at the next
  controller step, then draws); every client does this repeatedly while all run;
* server memory: resident set growth per session (psutil), and server CPU load;
* then, unless ``--no-browser``, what chromium paints (SwiftShader, no GPU) against
  a fresh server: see :mod:`benchmarks.dashboard_paint` (paint rate in low-graphics
  mode, slider to painted readout, three tabs opened together).

Writes ``--out`` (default ``bench-out/dashboard.json``) with the machine's load
(``uptime``) before and after, and prints a table. Targets: >= 30 updates/s,
<= 200 ms latency, real time, with 10 sessions; <= 50 MB per session; in the browser
>= 20 painted updates/s, <= 300 ms median slider latency, 3 tabs live within 5 s.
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
from web.controls import W1_SLIDER, W4_SLIDER, format_weight  # noqa: E402

RESULTS = ROOT / "bench-out" / "dashboard.json"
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
        self.updates: list[tuple[float, float]] = []  # (received, simulated t)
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
    proc = subprocess.Popen(
        [sys.executable, "-c", SERVER_CODE],
        cwd=ROOT,
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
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
    "PID+FSA": (
        "W4 slider",
        [round(0.1 * k, 1) for k in range(40)],
        lambda pos: f"W4 {format_weight(W4_SLIDER.value(pos))} N/J",
    ),
    "MPC1": (
        "W1 slider",
        [round(-6.0 + 0.1 * k, 1) for k in range(50)],
        lambda pos: f"W1 {format_weight(W1_SLIDER.value(pos))} 1/J",
    ),
    "MPC2": (
        "delta (mm)",
        [0.5 * k for k in range(1, 40)],
        lambda pos: f"delta {pos * 1e-3 * 1e3:g} mm",
    ),
}


def measure_latency(
    probe: ProbeClient, watcher: Watcher, knob: str, changes: int, rng
) -> list[float]:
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
                if (
                    watcher.tuning_text
                    and want in watcher.tuning_text
                    and watcher.tuning_seen_at >= sent
                ):
                    out.append(watcher.tuning_seen_at - sent)
                    break
            time.sleep(0.002)
        time.sleep(rng.uniform(0.2, 0.5))
    return out


def take_screenshot(port: int, path: Path) -> None:
    """A 1366x768 view of a fresh tab, 12 s into the default trajectory."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = launch_chromium(p)
        page = browser.new_page(viewport={"width": 1366, "height": 768})
        page.goto(f"http://127.0.0.1:{port}")
        page.wait_for_selector("canvas", timeout=60000)
        page.get_by_text("W4 slider").first.wait_for(timeout=60000)
        time.sleep(12.0)
        page.evaluate(
            "document.querySelectorAll('.mantine-Notification-root').forEach(n => n.remove())"
        )
        page.screenshot(path=str(path))
        browser.close()


def run_scenario(
    n_sessions: int,
    speed: str,
    seconds: float,
    changes: int,
    plant: str = "ideal",
    controller: str = "PID+FSA",
) -> dict:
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
        time.sleep(3.0)  # settle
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
            lat_lists[i] = measure_latency(
                probes[i], watchers[i], controller, changes, np.random.default_rng(i)
            )

        threads = [threading.Thread(target=worker, args=(i,)) for i in range(n_sessions)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        latencies = np.array([x for lst in lat_lists for x in lst])
        rss_n = server.memory_info().rss
        result = {
            "sessions": n_sessions,
            "speed": speed,
            "plant": plant,
            "controller": controller,
            "window_s": seconds,
            "updates_per_s": {
                "min": float(np.min(rates)),
                "median": float(np.median(rates)),
                "max": float(np.max(rates)),
            },
            "achieved_speed": {"min": float(np.min(speeds)), "median": float(np.median(speeds))},
            "behind_fraction_max": float(np.max(behind)),
            "latency_ws_s": _stats(latencies),
            "server_cpu_cores": cpu_load,
            "server_rss_mb": {
                "idle": rss0 / 2**20,
                "loaded": rss_n / 2**20,
                "per_session": (rss_n - rss0) / 2**20 / n_sessions,
            },
        }
    finally:
        for probe in probes:
            probe.close()
        stop_server(proc)
    return result


def _stats(values: np.ndarray) -> dict:
    if values.size == 0:
        return {"n": 0}
    return {
        "n": int(values.size),
        "median": float(np.median(values)),
        "p95": float(np.percentile(values, 95)),
        "max": float(values.max()),
        "all": [round(float(v), 4) for v in values],
    }


def print_table(results: list[dict]) -> None:
    head = (
        f"{'sessions':>8} {'speed':>5} {'upd/s min':>9} {'med':>5} {'sim x':>6} "
        f"{'behind':>6} {'ws lat med':>10} {'p95':>6} {'max':>6} {'MB/sess':>7} {'cpu':>5}"
    )
    print(head)
    print("-" * len(head))
    for r in results:
        ws = r["latency_ws_s"]

        def ms(d, k):
            return f"{d[k] * 1e3:.0f}ms" if d.get("n") else "-"

        print(
            f"{r['sessions']:>8} {r['speed']:>5} {r['updates_per_s']['min']:>9.1f} "
            f"{r['updates_per_s']['median']:>5.1f} {r['achieved_speed']['min']:>6.2f} "
            f"{r['behind_fraction_max']:>6.0%} {ms(ws, 'median'):>10} {ms(ws, 'p95'):>6} "
            f"{ms(ws, 'max'):>6} {r['server_rss_mb']['per_session']:>7.1f} "
            f"{r['server_cpu_cores']:>5.2f}"
        )


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _print_browser(b: dict) -> None:
    rate, lat, tabs = b["paint_low_graphics"], b["slider_to_paint_s"], b["three_tabs_live_s"]
    print(
        f"browser, low graphics: {rate['per_s']:.1f} painted readout updates/s "
        f"(target >= 20: {'met' if rate['met'] else 'NOT met'})"
    )
    print(
        f"browser slider to painted readout: median {lat['median'] * 1e3:.0f} ms over "
        f"{lat['n']} (target <= 300 ms: {'met' if lat['met'] else 'NOT met'})"
    )
    print(
        "three tabs opened together, live after: "
        + ", ".join(f"{v:.1f} s" for v in tabs["each"])
        + f" (target <= 5 s: "
        f"{'met' if tabs['met'] else 'NOT met'})"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", default="1,10", help="comma list (default 1,10)")
    parser.add_argument("--speeds", default="1x", help="comma list of 0.25x..4x (default 1x)")
    parser.add_argument("--seconds", type=float, default=10.0, help="rate window per scenario")
    parser.add_argument("--changes", type=int, default=10, help="slider changes per client")
    parser.add_argument("--no-browser", action="store_true", help="skip the chromium part")
    parser.add_argument("--screenshot", type=Path, help="save a 1366x768 screenshot here")
    parser.add_argument("--plant", choices=["ideal", "hydraulic"], default="ideal")
    parser.add_argument("--controller", choices=list(KNOBS), default="PID+FSA")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    load_before = _uptime()
    results = []
    for speed in args.speeds.split(","):
        for n in (int(s) for s in args.sessions.split(",")):
            print(
                f"scenario: {n} session(s) at {speed}, {args.controller}, {args.plant} plant ...",
                flush=True,
            )
            results.append(
                run_scenario(n, speed, args.seconds, args.changes, args.plant, args.controller)
            )
    print_table(results)
    browser = None
    if not args.no_browser and shutil.which("chromium"):
        from benchmarks.dashboard_paint import measure_browser

        print("browser: paint rate, slider latency, three tabs ...", flush=True)
        proc, port = start_server()
        try:
            load_browser = _uptime()
            browser = measure_browser(f"http://127.0.0.1:{port}", args.seconds, args.changes)
            browser["load_before"] = load_browser
            _print_browser(browser)
            if args.screenshot is not None:
                take_screenshot(port, args.screenshot)
        finally:
            stop_server(proc)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "benchmark": "dashboard",
                "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "machine": {
                    "cpus": os.cpu_count(),
                    "python": platform.python_version(),
                    "platform": platform.platform(),
                },
                "load": {"before": load_before, "after": _uptime()},
                "method": __doc__,
                "results": results,
                "browser": browser,
            },
            indent=2,
        )
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

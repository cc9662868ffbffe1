"""The test suite's cost and its stress check: passes of pytest, optionally beside busy loops.

Each pass runs ``python3 -m pytest`` (with the arguments after ``--``) and prints one line:
its exit status, wall seconds, CPU seconds and the load average when it ended. Two CPU
counts are given:

* ``suite_cpu_s``: user + system time of the pytest process and every process below it
  (xdist workers, servers, their worker processes, browsers), from ``getrusage``; it does
  not count other processes, so it holds on a shared machine. ``getrusage`` counts only
  processes their parent waited for, so the script makes itself the child subreaper
  (Linux): a process whose parent ended, or was killed, without waiting for it (a
  server's forkserver, a killed server's workers) is handed to the script, which waits
  for it when the pass ends. What still runs then was left behind by the suite: the pass
  line counts those processes (``left_running``), and the script kills and waits for them
  after a grace time, so their CPU counts too;
* ``machine_cpu_s``: busy time of the whole machine over the pass, from ``/proc/stat``
  (Linux); equal to the first on an otherwise idle machine, and meaningless beside busy
  loops.

``--busy K`` starts K processes that spin on a core for the whole run (the stress check:
the suite must pass beside them); they are stopped when the script ends, however it ends.

Usage, from the repository root with the kernels cached (``ddc warmup``)::

    python3 benchmarks/suite.py                        # one pass: the suite's CPU-seconds
    python3 benchmarks/suite.py --passes 5 --busy 2    # the stress check
    python3 benchmarks/suite.py --passes 1 --busy 2 -- tests/core/test_levels.py -q

The exit status is 0 only if every pass passed. ``--out FILE.json`` also writes the passes.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import platform
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Spins until killed, or until its parent is gone (the script was killed with SIGKILL).
_SPIN = "import os\nparent = os.getppid()\nwhile os.getppid() == parent:\n    pass\n"
_PR_SET_CHILD_SUBREAPER = 36  # from <linux/prctl.h>
# How long a process left behind by a pass may take to end by itself before it is killed
# (a forkserver notices its server is gone within moments).
LEFTOVER_GRACE_S = 10.0


def become_subreaper() -> bool:
    """Have orphaned descendants handed to this process (Linux ``prctl``); False elsewhere."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _children() -> dict[int, str]:
    """This process's children and their states (``R``, ``S``, ``Z``...), from ``/proc``."""
    me, found = os.getpid(), {}
    try:
        entries = list(Path("/proc").iterdir())
    except OSError:
        return found  # not Linux: no subreaper either
    for entry in entries:
        if not entry.name.isdigit():
            continue
        try:
            # pid (comm) state ppid ...: comm may hold spaces and parentheses
            state, ppid = (entry / "stat").read_text().rsplit(")", 1)[1].split()[:2]
        except OSError:
            continue  # ended meanwhile
        if int(ppid) == me:
            found[int(entry.name)] = state
    return found


def reap_leftovers(keep: set[int]) -> int:
    """Wait for every child but ``keep`` (the orphans handed over in a pass), killing those
    still alive after the grace time; how many of them still ran when this was called."""
    running = sum(state != "Z" for pid, state in _children().items() if pid not in keep)
    deadline = time.monotonic() + LEFTOVER_GRACE_S
    while leftover := [pid for pid in _children() if pid not in keep]:
        for pid in leftover:
            if os.waitpid(pid, os.WNOHANG)[0] == 0 and time.monotonic() > deadline:
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.05)
    return running


def machine_busy_s() -> float | None:
    """Seconds all CPUs have spent busy since boot (``/proc/stat``), or None off Linux."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]
    except OSError:
        return None
    # user nice system idle iowait irq softirq steal (guest time is inside user and nice)
    ticks = [int(f) for f in fields[:8]]
    busy = sum(ticks) - ticks[3] - ticks[4]
    return busy / os.sysconf("SC_CLK_TCK")


def children_cpu_s() -> float:
    """User + system seconds of every child this process waited for so far (with what each
    of them waited for)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_pass(pytest_args: list[str], keep: set[int]) -> dict:
    """Run pytest once and wait for what it left (all children but ``keep``); its status,
    wall seconds, CPU seconds, the processes left running and the load at its end."""
    machine0, suite0, t0 = machine_busy_s(), children_cpu_s(), time.perf_counter()
    status = subprocess.call([sys.executable, "-m", "pytest", *pytest_args], cwd=ROOT)
    wall_s = time.perf_counter() - t0
    left_running = reap_leftovers(keep)
    machine1 = machine_busy_s()
    return {
        "returncode": status,
        "wall_s": round(wall_s, 2),
        "suite_cpu_s": round(children_cpu_s() - suite0, 2),
        "left_running": left_running,
        "machine_cpu_s": (
            None if machine0 is None or machine1 is None else round(machine1 - machine0, 2)
        ),
        "load_average": [round(x, 2) for x in os.getloadavg()],
    }


def start_busy_loops(count: int) -> list[subprocess.Popen]:
    """``count`` processes that each keep one core busy until killed."""
    return [subprocess.Popen([sys.executable, "-c", _SPIN]) for _ in range(count)]


def stop(processes: list[subprocess.Popen]) -> None:
    """Kill and reap ``processes``."""
    for process in processes:
        process.kill()
    for process in processes:
        process.wait()


def _raise_on_term(signum, frame) -> None:
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--passes", type=int, default=1, help="passes to run, 1..100")
    parser.add_argument("--busy", type=int, default=0, help="busy-loop processes beside, 0..64")
    parser.add_argument("--out", type=Path, help="also write the passes to this JSON file")
    parser.add_argument("pytest_args", nargs="*", help="arguments for pytest (after --)")
    args = parser.parse_args(argv)
    if not 1 <= args.passes <= 100:
        parser.error(f"--passes: 1..100, got {args.passes}")
    if not 0 <= args.busy <= 64:
        parser.error(f"--busy: 0..64, got {args.busy}")
    signal.signal(signal.SIGTERM, _raise_on_term)
    subreaper = become_subreaper()
    busy = start_busy_loops(args.busy)
    passes = []
    try:
        for number in range(1, args.passes + 1):
            result = run_pass(args.pytest_args, {p.pid for p in busy})
            passes.append(result)
            verdict = "passed" if result["returncode"] == 0 else "FAILED"
            print(
                f"pass {number}/{args.passes}: {verdict} (exit {result['returncode']}), "
                f"{result['wall_s']:.1f} s wall, suite {result['suite_cpu_s']:.1f} CPU-s, "
                f"machine {result['machine_cpu_s']} CPU-s, "
                f"left running {result['left_running']}, load average "
                f"{' '.join(f'{x:.2f}' for x in result['load_average'])}, busy loops {args.busy}",
                flush=True,
            )
    finally:
        stop(busy)
    failed = sum(p["returncode"] != 0 for p in passes)
    print(f"{len(passes) - failed} of {len(passes)} passes passed beside {args.busy} busy loops")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        record = {
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
            "busy_loops": args.busy,
            "subreaper": subreaper,
            "pytest_args": args.pytest_args,
            "passes": passes,
        }
        args.out.write_text(json.dumps(record, indent=2) + "\n")
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())

"""``benchmarks/suite.py`` counts the CPU of processes whose parent never waited for them."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# A child leaves two grandchildren and exits without waiting for them: one burns CPU and
# has ended when the reaping starts, the other sleeps on until it is killed. The script,
# as the suite's subreaper, must count the first one's CPU and see the second one running.
PROBE = """
import json, os, sys, time
sys.path.insert(0, "benchmarks")
import suite

suite.LEFTOVER_GRACE_S = 0.2
subreaper = suite.become_subreaper()
read, write = os.pipe()
child = os.fork()
if child == 0:
    if os.fork() == 0:
        start = time.process_time()
        while time.process_time() - start < BURN_S:
            pass
        os.write(write, str(os.getpid()).encode())
        os._exit(0)
    if os.fork() == 0:
        time.sleep(600)
    os._exit(0)
os.waitpid(child, 0)
burner = int(os.read(read, 20))
while suite._children().get(burner) != "Z":  # ended, not yet waited for
    time.sleep(0.01)
left_running = suite.reap_leftovers(set())
print(json.dumps({"subreaper": subreaper, "cpu_s": suite.children_cpu_s(),
                  "left_running": left_running, "children": len(suite._children())}))
"""
BURN_S = 0.5


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a subreaper needs Linux")
def test_an_orphans_cpu_is_counted_and_a_process_left_running_is_seen():
    probe = PROBE.replace("BURN_S", repr(BURN_S))
    done = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["subreaper"] is True
    # The child alone (a fork that exits at once) costs far less than the orphan's burn.
    assert result["cpu_s"] >= BURN_S
    assert result["left_running"] == 1  # the sleeper, killed after the grace time
    assert result["children"] == 0  # every one waited for

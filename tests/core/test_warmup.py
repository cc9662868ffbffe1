"""Compiling ahead: ``ddc warmup``, the first-run notice, the cold-cache test and the
worker pools' preload.

The slow test runs ``ddc`` in subprocesses whose ``NUMBA_CACHE_DIR`` starts empty, so the
kernels really compile (10-35 s on a shared machine); which groups a run warms is a pure
test.
"""

import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from ddc_core.config import SimulationConfig
from ddc_core.sweeps import local_executor
from ddc_core.warmup import NOTICE, TASKS, tasks_for, warm

ROOT = Path(__file__).resolve().parents[2]

# Every way a run reaches the kernels: each plant under PID+FSA (fused and step by step),
# MPC1 and MPC2 with the exact solver on each plant, the DE solver; PID+FSA and MPC1 reading
# a noisy sensor or under a truth (a study's draws); then the cold test.
EVERY_PATH = """
from ddc_core.config import SimulationConfig
from ddc_core.simulation import simulate
from ddc_core.warmup import TASKS
study = ({"sensor": {"position_noise_m": 1e-5}}, {"truth": {"bulk_modulus_pa": 1.2e9}})
for plant in ("ideal", "hydraulic", "lag"):
    for controller in ({"kind": "pid"}, {"kind": "mpc1", "w1": 1e-5}, {"kind": "mpc2"},
                       {"kind": "mpc2", "solver": "de", "de_maxiter": 2}):
        for extra in ({},) + (study if controller["kind"] != "mpc2" else ()):
            for fused in (True, False):
                config = SimulationConfig.model_validate(
                    {"plant": {"kind": plant}, "controller": controller, "duration_s": 0.3,
                     **extra})
                assert simulate(config, fused=fused).status == "completed"
print("cold:", [task.is_cold() for task in TASKS])
print("index missing:", [task.index_missing() for task in TASKS])
"""


LOAD_CACHED = "from ddc_core.warmup import load_cached\nprint(load_cached())"


def run(args: list[str], cache: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(cache)}
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
    )


def finished_tasks(line: str) -> list[tuple[int, int, str, float]]:
    """(number, of, name, seconds) of each ``[n/of] name X s`` in a warm-up line."""
    return [
        (int(n), int(of), name, float(s))
        for n, of, name, s in re.findall(r"\[(\d)/(\d)\] ([^\[;]+?) ([0-9.]+) s", line)
    ]


def cache_files(cache: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(cache)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in cache.rglob("*")
        if p.is_file()
    }


def test_a_run_warms_only_the_groups_its_plant_controller_and_sensor_use():
    ideal, hydraulic, sensor, solver = TASKS
    assert tasks_for("ideal", "pid") == (ideal,)
    assert tasks_for("lag", "pid") == (ideal,)  # the lag plant runs in the ideal kernel
    assert tasks_for("hydraulic", "pid") == (hydraulic,)
    assert tasks_for("hydraulic", "mpc2") == (hydraulic, solver)
    assert tasks_for("lag", "mpc1") == (ideal, solver)
    assert tasks_for("ideal", "pid", sensed=True) == (ideal, sensor)
    assert tasks_for("hydraulic", "mpc1", sensed=True) == (hydraulic, sensor, solver)


def test_the_sensor_group_runs_the_sensor_kernels_a_sensed_run_calls_from_python():
    sensor = TASKS[2]
    assert not sensor.fused and SimulationConfig.model_validate(sensor.config).sensed
    assert SimulationConfig.model_validate({"truth": {"bulk_modulus_pa": 1.2e9}}).sensed
    assert not SimulationConfig().sensed
    probe = (
        "from ddc_core.warmup import TASKS\n"
        "print([bool(d.overloads) for d in TASKS[2].dispatchers()])\n"
        "TASKS[2].run()\n"
        "print([bool(d.overloads) for d in TASKS[2].dispatchers()])"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert done.stdout.splitlines() == ["[False, False]", "[True, True]"], done.stderr


@pytest.mark.slow
def test_a_cold_cache_compiles_on_first_use_and_ddc_warmup_compiles_every_kernel(tmp_path):
    cache = tmp_path / "numba"
    # The first run compiles its own group only, and says so; the second says nothing.
    first = run(["-m", "ddc_cli", "simulate", "--duration", "1", "--no-progress"], cache)
    assert first.returncode == 0, first.stderr
    line = first.stderr.splitlines()[0]
    assert line.startswith(NOTICE) and " [1/1] ideal plant + PID+FSA " in line, first.stderr
    assert " done in " in line and first.stdout.startswith("completed: simulated 1 s")
    second = run(["-m", "ddc_cli", "simulate", "--duration", "1", "--no-progress"], cache)
    assert second.returncode == 0 and "compiling" not in second.stderr, second.stderr
    # The worker pools' preload loads that group and compiles none of the others.
    ideal_only = cache_files(cache)
    preload = run(["-c", LOAD_CACHED], cache)
    assert preload.stdout.strip() == repr([TASKS[0].name]), preload.stderr
    assert cache_files(cache) == ideal_only

    done = run(["-m", "ddc_cli", "warmup"], cache)
    assert done.returncode == 0, done.stderr
    # Each group once (the cached one loads), numbered in the order they finished.
    finished = finished_tasks(done.stderr)
    assert [(n, of) for n, of, *_ in finished] == [(n, 4) for n in (1, 2, 3, 4)]
    assert sorted(name for _, _, name, _ in finished) == sorted(task.name for task in TASKS)
    assert done.stdout.startswith("kernels ready in ") and str(cache) in done.stdout
    compiled = cache_files(cache)
    assert any(name.endswith(".nbc") for name in compiled)
    every = run(["-c", EVERY_PATH], cache)
    assert every.returncode == 0, every.stderr
    assert "cold: [False, False, False, False]" in every.stdout
    assert "index missing: [False, False, False, False]" in every.stdout
    assert cache_files(cache) == compiled  # nothing compiled, nothing rewritten
    # A kernel whose cache index is gone counts as cold; the others stay warm.
    [index] = cache.rglob("engine_pid._pid_block_hydraulic-*.nbi")
    index.unlink()
    again = run(
        [
            "-c",
            "from ddc_core.warmup import TASKS\n"
            "print([task.index_missing() for task in TASKS])\n"
            "print([task.is_cold() for task in TASKS])",
        ],
        cache,
    )
    assert again.stdout.split("\n")[:2] == ["[False, True, False, False]"] * 2, again.stderr


def test_an_empty_cache_is_seen_without_importing_numba_and_nothing_is_preloaded(tmp_path):
    probe = (
        "import sys\nfrom ddc_core.warmup import TASKS\n"
        "print([task.index_missing() for task in TASKS], 'numba' in sys.modules)\n" + LOAD_CACHED
    )
    done = run(["-c", probe], tmp_path / "empty")
    assert done.stdout.splitlines() == ["[True, True, True, True] False", "[]"], done.stderr
    assert not [name for name in cache_files(tmp_path / "empty") if name.endswith(".nbc")]


def kernels_loaded() -> list[bool]:
    """Whether the first kernel of each warm-up group (the one a run calls first: the
    fused loops and the solver) has a compiled overload in this process."""
    return [bool(task.dispatchers()[0].overloads) for task in TASKS]


def test_pool_workers_fork_with_the_cached_kernels_loaded():
    with local_executor(1) as pool:  # the worker runs nothing before this call
        loaded = pool.submit(kernels_loaded).result(timeout=120)
    assert loaded == [True, True, True, True]


@pytest.mark.parametrize("jobs", [1, 2])
def test_warm_runs_each_task_once_in_this_process_or_in_parallel(jobs):
    line = io.StringIO()
    total = warm(TASKS[:2], line, only_cold=False, notice="warming", jobs=jobs)
    finished = finished_tasks(line.getvalue())
    assert line.getvalue().startswith("warming") and line.getvalue().endswith(" s\n")
    assert [(n, of) for n, of, *_ in finished] == [(1, 2), (2, 2)]
    names = [name for _, _, name, _ in finished]
    expected = [task.name for task in TASKS[:2]]
    if jobs == 1:  # in this process, in order
        assert names == expected
    else:  # in parallel processes, as they finish
        assert sorted(names) == sorted(expected)
    assert total >= max(s for *_, s in finished) - 0.05  # printed to 0.1 s

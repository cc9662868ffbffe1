"""``ddc study FILE``: run (or resume) a study on the local pool or Dask, then report."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import time
from collections.abc import Iterator
from concurrent.futures import Executor
from pathlib import Path

from ..errors import InputError

__all__ = ["add_study_args", "study_executor"]

MAX_WORKERS = 64


def add_study_args(p: argparse.ArgumentParser) -> None:
    """The flags of ``ddc study``."""
    p.add_argument("file", type=Path, help="study file (.toml or .json)")
    p.add_argument(
        "--out", type=Path, required=True, help="output folder (made if missing; resumed if not)"
    )
    p.add_argument(
        "--executor",
        default="local",
        help="'local' (a process pool) or 'dask://HOST:PORT' (a running Dask scheduler)",
    )
    p.add_argument(
        "--workers", type=int, help=f"local worker processes, 1..{MAX_WORKERS} (default: cores)"
    )
    p.add_argument("--no-report", action="store_true", help="store the runs, write no report")
    p.set_defaults(func=_cmd_study)


@contextlib.contextmanager
def study_executor(spec: str, workers: int | None) -> Iterator[Executor]:
    """The executor ``spec`` names: the local forkserver pool or a Dask client's.

    Raises
    ------
    InputError
        For another scheme, or a Dask scheduler that does not answer.
    """
    if spec == "local":
        from ..sweeps import local_executor

        pool = local_executor(workers)
        try:
            yield pool
        finally:
            pool.shutdown(cancel_futures=True)
        return
    if not spec.startswith(("dask://", "tcp://", "tls://")):
        raise InputError(f"--executor {spec}: use 'local' or 'dask://HOST:PORT'")
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--executor: dask distributed is not installed") from None
    address = "tcp://" + spec.removeprefix("dask://") if spec.startswith("dask://") else spec
    try:
        client = Client(address, timeout=10)
    except OSError as exc:
        raise InputError(f"--executor {spec}: no Dask scheduler answers ({exc})") from None
    try:
        yield client.get_executor(pure=False)
    finally:
        client.close()


class _StopOnSignal:
    """The first Ctrl-C (or SIGTERM) asks the study to stop after the runs in flight."""

    def __init__(self) -> None:
        self.stop = False

    def __enter__(self) -> _StopOnSignal:
        self._old = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

    def _handle(self, signum: int, frame: object) -> None:
        if self.stop:  # a second one: stop now
            raise KeyboardInterrupt
        self.stop = True
        print("\nstopping after the runs in flight (again to stop now)...", file=sys.stderr)


class _Progress:
    """``stored/total``, rate and ETA, on one line on a terminal, else every 10 s."""

    def __init__(self, stream) -> None:
        self.stream = stream
        self.tty = stream.isatty()
        self.start = time.perf_counter()
        self.first: int | None = None
        self.last = 0.0

    def __call__(self, stored: int, total: int) -> None:
        now = time.perf_counter()
        if self.first is None:
            self.first = stored
        if stored < total and now - self.last < (0.2 if self.tty else 10.0):
            return
        self.last = now
        rate = (stored - self.first) / max(now - self.start, 1e-9)
        eta = f"{(total - stored) / rate:.0f} s" if rate > 0 else "?"
        line = f"runs {stored}/{total}  {rate:.2f} runs/s  eta {eta}"
        self.stream.write(f"\r{line}" if self.tty else line + "\n")
        if self.tty and stored >= total:
            self.stream.write("\n")
        self.stream.flush()


def _executor_name(spec: str, workers: int | None) -> str:
    if spec != "local":
        return spec
    return f"local pool, {workers or os.cpu_count()} workers"


def _cmd_study(args: argparse.Namespace) -> int:
    from .spec import load_spec

    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise InputError(f"--workers: must be 1..{MAX_WORKERS}, got {args.workers}")
    if args.out.exists() and not args.out.is_dir():
        raise InputError(f"--out {args.out}: is a file; give a folder (made if missing)")
    if not args.file.is_file():
        raise InputError(f"{args.file}: no such study file")
    try:
        spec = load_spec(args.file)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    from ..warmup import TASKS, warm
    from .report import write_report
    from .runner import run_study

    warm(TASKS, sys.stderr)
    with study_executor(args.executor, args.workers) as executor, _StopOnSignal() as stop:
        try:
            done = run_study(
                spec,
                args.out,
                executor,
                progress=_Progress(sys.stderr),
                should_stop=lambda: stop.stop,
                executor_name=_executor_name(args.executor, args.workers),
            )
        except ValueError as exc:  # another study in that folder
            raise InputError(str(exc)) from None
    print(
        f"{done.ran} runs now, {done.skipped} stored before, of {done.total}, "
        f"in {done.wall_s:.1f} s"
    )
    if not done.complete:
        print("stopped: run the same command again to resume", file=sys.stderr)
        return 130
    if not args.no_report:
        report = write_report(spec, args.out)
        print(f"wrote {report}")
    return 0

"""What one class-standing request costs with a full class: ``GET /v1/challenge`` reads
every stored try. Measures, side by side in one run, the median time of the standing
computed from tries parsed anew from SQLite and from the kept (parsed) tries, for
``--students`` keys with ``--tries`` each; prints a table, writes JSON.

Usage: ``python benchmarks/class_tries.py [--students 30] [--tries 500] [--repeats 7]
[--out benchmarks/results/class_tries.json]`` from the repository root.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from server.class_models import Challenge, TryIn  # noqa: E402
from server.class_store import ClassStore  # noqa: E402
from server.ranking import status_for  # noqa: E402
from server.store import Store  # noqa: E402

A_TRY = {
    "settings": {"controller": "PID+FSA", "plant": "hydraulic", "trajectory": "paper"},
    "start_s": 0.0,
    "end_s": 38.0,
    "e_rms_mm": 1.0,
    "e_max_mm": 2.0,
    "p_used_kw": 1.0,
    "n_shift": 3,
    "whole_loop": True,
}


def median_s(call, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--students", type=int, default=30)
    parser.add_argument("--tries", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/class_tries.json")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        store = ClassStore(Store(Path(folder) / "data" / "ddc.sqlite"))
        body = TryIn.model_validate(A_TRY).model_dump_json()
        rows = [
            ("try_" + uuid.uuid4().hex, f"key_{n % args.students}", time.time(), body)
            for n in range(args.students * args.tries)
        ]
        with store.store._transaction() as conn:
            conn.executemany(
                "INSERT INTO tries (id, owner, created_at, try_json) VALUES (?, ?, ?, ?)", rows
            )
        challenge = Challenge()
        parsed = median_s(lambda: status_for("key_1", store._read(), challenge), args.repeats)
        store.tries()
        kept = median_s(lambda: status_for("key_1", store.tries(), challenge), args.repeats)
    result = {
        "tries": len(rows),
        "parsed_each_request_s": parsed,
        "kept_s": kept,
        "ratio": parsed / kept,
        "repeats": args.repeats,
        "load_average_1min": os.getloadavg()[0],
    }
    print(
        f"{len(rows)} tries: standing from SQLite {parsed * 1e3:.1f} ms, "
        f"from kept tries {kept * 1e3:.1f} ms (x{parsed / kept:.1f}), "
        f"load {result['load_average_1min']:.2f}"
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Benchmark of the exact MPC solver; the same as ``ddc bench`` (see docs/mpc.md).

Usage: ``python3 benchmarks/solver.py [--cold] [--quick] [--out PATH]`` (default
``bench-out/solver[_cold][_quick].json``; refresh the committed numbers on purpose with
``--out benchmarks/results/solver_cold.json``).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ddc_cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))

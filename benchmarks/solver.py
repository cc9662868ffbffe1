"""Benchmark of the exact MPC solver (same as ``ddc bench``); see docs/mpc.md.

Usage: ``python3 benchmarks/solver.py [--quick] [--out benchmarks/results]``.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ddc_core.mpc.bench import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())

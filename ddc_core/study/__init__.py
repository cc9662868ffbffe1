"""Paired Monte Carlo studies of model mismatch, sensor imperfections and faults.

A :class:`StudySpec` (a JSON or TOML file) names the draws, the distribution of each
varied field and the controllers; :func:`run_study` runs every draw with every
controller on the same truth and noise, on any executor, resumable from its SQLite
store; :func:`write_report` turns the store into a CSV, plots and a markdown report.
"""

from importlib import import_module

__all__ = [
    "StudySpec",
    "Uniform",
    "Normal",
    "load_spec",
    "StudyStore",
    "StudyRun",
    "run_study",
    "run_study_point",
]

_HOME = {
    "StudySpec": "spec",
    "Uniform": "spec",
    "Normal": "spec",
    "load_spec": "spec",
    "StudyStore": "store",
    "StudyRun": "runner",
    "run_study": "runner",
    "run_study_point": "runner",
}


def __getattr__(name: str):
    """Load a submodule on first use (``ddc``'s parser imports only the CLI module)."""
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"{__name__}.{_HOME[name]}"), name)

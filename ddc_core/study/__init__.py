"""Paired Monte Carlo studies of model mismatch, sensor imperfections and faults.

A :class:`StudySpec` (a JSON or TOML file) names the draws, the distribution of each
varied field and the controllers; :func:`run_study` runs every draw with every
controller on the same truth and noise, on any executor, resumable from its SQLite
store; :func:`write_report` turns the store into a CSV, plots and a markdown report.
"""

from .runner import StudyRun, run_study, run_study_point
from .spec import Normal, StudySpec, Uniform, load_spec
from .store import StudyStore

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

"""Claim 6 read on the energy-against-error fronts of each controller family.

A family's front is its non-dominated runs: no other run of the family has both less
energy and less error. "Tuned to the same error" is read on the fronts as the least
energy with e_mse at most the common error (the paper's "maximum 3 mm^2"); two readings
go beside it, never in its place: the least energy with e_mse in the band
``(1 - tolerance) * target .. target`` (the tuner's), and the energy interpolated at
exactly the target between runs next in parameter. The spread of a family's energy over
the runs next to the read one in parameter shows how much of a ratio one tuned point
carries by chance.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..sweeps import pareto_front

__all__ = [
    "Run",
    "FrontReading",
    "energy_front",
    "least_within",
    "least_in_band",
    "energy_at_error",
    "neighbour_energies",
    "read_front",
    "runs_from_history",
]


@dataclass(frozen=True)
class Run:
    """One run of a family: its parameter value, error, energy and shifts."""

    value: float
    e_mse_mm2: float
    p_used_kw: float
    n_shift: int | None = None


@dataclass(frozen=True)
class FrontReading:
    """A family's front and the three readings of it at the common error.

    ``within`` (the headline) and ``band`` are runs or None where no run qualifies;
    ``at_target_kw`` is None where no two runs next in parameter bracket the target. ``neighbours``
    are the runs next to ``within`` in parameter value, ``within`` among them.
    """

    front: list[Run]
    within: Run | None
    band: Run | None
    at_target_kw: float | None
    neighbours: list[Run]


def runs_from_history(history) -> list[Run]:
    """Runs from a tuner history of (value, e_mse, P_used[, N_shift]) tuples."""
    return [
        Run(
            float(h[0]), float(h[1]), float(h[2]), None if len(h) < 4 or h[3] is None else int(h[3])
        )
        for h in history
    ]


def energy_front(runs: list[Run]) -> list[Run]:
    """The non-dominated runs (:func:`ddc_core.sweeps.pareto_front`), by ascending error
    (so by descending energy)."""
    front = pareto_front([(r.p_used_kw, r.e_mse_mm2) for r in runs])
    return sorted((runs[i] for i in front), key=lambda r: r.e_mse_mm2)


def least_within(runs: list[Run], target: float) -> Run | None:
    """The least-energy run with e_mse at most ``target`` (always on the front)."""
    return min((r for r in runs if r.e_mse_mm2 <= target), key=_energy, default=None)


def least_in_band(runs: list[Run], target: float, tolerance: float) -> Run | None:
    """The least-energy run with e_mse in ``(1 - tolerance) * target .. target``."""
    band = [r for r in runs if (1.0 - tolerance) * target <= r.e_mse_mm2 <= target]
    return min(band, key=_energy, default=None)


def energy_at_error(runs: list[Run], target: float) -> float | None:
    """The least energy at exactly ``target`` as the parameter sweeps: P_used linear in
    e_mse between each two runs next in parameter whose errors bracket the target, the
    least over those crossings (None where the error never crosses it)."""
    ordered = sorted(runs, key=lambda r: r.value)
    found = [
        a.p_used_kw
        + (target - a.e_mse_mm2) / (b.e_mse_mm2 - a.e_mse_mm2) * (b.p_used_kw - a.p_used_kw)
        for a, b in zip(ordered, ordered[1:], strict=False)
        if a.e_mse_mm2 != b.e_mse_mm2
        and min(a.e_mse_mm2, b.e_mse_mm2) <= target <= max(a.e_mse_mm2, b.e_mse_mm2)
    ]
    return min(found, default=None)


def neighbour_energies(runs: list[Run], run: Run, count: int = 2) -> list[Run]:
    """``run`` and up to ``count`` runs on each side of it in parameter value."""
    ordered = sorted(runs, key=lambda r: r.value)
    i = ordered.index(run)
    return ordered[max(0, i - count) : i + count + 1]


def read_front(runs: list[Run], target: float, tolerance: float) -> FrontReading:
    """A family's front and its readings at ``target`` (see the module docstring)."""
    front = energy_front(runs)
    within = least_within(runs, target)
    return FrontReading(
        front,
        within,
        least_in_band(runs, target, tolerance),
        energy_at_error(runs, target),
        neighbour_energies(runs, within) if within is not None else [],
    )


def _energy(run: Run) -> float:
    return run.p_used_kw

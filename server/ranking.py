"""The challenge's ranking, and the class's tries as CSV for grading."""

from __future__ import annotations

import csv
import io

from .class_models import Challenge, ChallengeStatus, ClassTryPublic, TryPublic

__all__ = ["meets", "ranked", "status_for", "class_csv", "CSV_COLUMNS"]

# (CSV header with its unit, field of ClassTryPublic or of its settings)
CSV_COLUMNS: tuple[tuple[str, str], ...] = (
    ("student", "student"),
    ("try_id", "id"),
    ("stored_at_unix_s", "created_at"),
    ("controller", "controller"),
    ("plant", "plant"),
    ("trajectory", "trajectory"),
    ("w1_per_j", "w1"),
    ("delta_mm", "delta_mm"),
    ("sample_time_s", "sample_time_s"),
    ("horizon_s", "horizon_s"),
    ("w4_n_per_j", "w4"),
    ("start_s", "start_s"),
    ("end_s", "end_s"),
    ("e_rms_mm", "e_rms_mm"),
    ("e_max_mm", "e_max_mm"),
    ("p_used_kw", "p_used_kw"),
    ("n_shift", "n_shift"),
    ("whole_loop", "whole_loop"),
)


def meets(entry: TryPublic, challenge: Challenge) -> bool:
    """Whether ``entry`` meets the target of ``challenge``."""
    return (
        entry.settings.plant == challenge.plant
        and entry.e_max_mm <= challenge.e_max_mm
        and (entry.whole_loop or not challenge.whole_loop)
    )


def ranked(tries: list[tuple[str, TryPublic]], challenge: Challenge) -> list[tuple[str, TryPublic]]:
    """The (owner, try) pairs that meet ``challenge``, least P_used first (ties: earlier)."""
    hits = [pair for pair in tries if meets(pair[1], challenge)]
    return sorted(hits, key=lambda pair: (pair[1].p_used_kw, pair[1].created_at))


def status_for(
    owner: str, tries: list[tuple[str, TryPublic]], challenge: Challenge | None
) -> ChallengeStatus:
    """What ``owner`` sees: the best value, how many qualify and their own best rank."""
    order = ranked(tries, challenge) if challenge is not None else []
    mine = [rank for rank, (who, _) in enumerate(order, start=1) if who == owner]
    return ChallengeStatus(
        challenge=challenge,
        qualifying=len(order),
        best_p_used_kw=order[0][1].p_used_kw if order else None,
        your_rank=mine[0] if mine else None,
        your_best_p_used_kw=order[mine[0] - 1][1].p_used_kw if mine else None,
    )


def class_csv(tries: list[ClassTryPublic]) -> str:
    """One row per try, units in the header."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([header for header, _ in CSV_COLUMNS])
    for entry in tries:
        fields = {**entry.model_dump(exclude={"settings"}), **entry.settings.model_dump()}
        writer.writerow([fields[name] for _, name in CSV_COLUMNS])
    return out.getvalue()

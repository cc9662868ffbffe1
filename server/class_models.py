"""Request and response bodies of the tries and the class routes (display units)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["TrySettings", "TryIn", "TryPublic", "ClassTryPublic", "Challenge", "ChallengeStatus"]

Controller = Literal["PID+FSA", "MPC1", "MPC2"]
Plant = Literal["ideal", "hydraulic", "lag"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class TrySettings(_Strict):
    """The dashboard's settings of a try, as its controls show them."""

    controller: Controller
    plant: Plant
    # A name as the dashboard's trajectory menu shows it; no character a spreadsheet
    # would read as the start of a formula (the CSV export carries it).
    trajectory: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9][\w .,()+-]*$")
    w1: float = Field(0.0, ge=0, le=1e9, description="MPC1 weight, m^-2")
    delta_mm: float = Field(3.0, ge=0, le=1e3, description="MPC2 error band, mm")
    sample_time_s: float = Field(0.1, gt=0, le=10, description="MPC sample time, s")
    horizon_s: float = Field(0.5, gt=0, le=100, description="MPC horizon, s")
    w4: float = Field(0.0, ge=0, le=1e9, description="PID+FSA weight W4, N/J")


class TryIn(_Strict):
    """One finished try of the dashboard: its settings and figures over its span."""

    settings: TrySettings
    start_s: float = Field(ge=0, le=1e7, description="simulated start, s")
    end_s: float = Field(ge=0, le=1e7, description="simulated end, s")
    e_rms_mm: float = Field(ge=0, le=1e6, description="RMS tracking error, mm")
    e_max_mm: float = Field(ge=0, le=1e6, description="largest tracking error, mm")
    p_used_kw: float = Field(ge=-1e6, le=1e6, description="mean power used, kW")
    n_shift: int = Field(ge=0, le=10**9, description="valve shifts")
    whole_loop: bool = Field(False, description="one whole loop of the trajectory")


class TryPublic(TryIn):
    """A stored try."""

    id: str
    created_at: float = Field(description="when the server stored it, Unix s")


class ClassTryPublic(TryPublic):
    """A stored try with its student (lecturer routes only)."""

    student: str = Field(description="the display name of the key file")
    owner: str


class Challenge(_Strict):
    """A target: on ``plant``, tries within ``e_max_mm`` rank by least P_used."""

    plant: Plant = "hydraulic"
    e_max_mm: float = Field(3.0, gt=0, le=1e3, description="largest error allowed, mm")
    whole_loop: bool = Field(True, description="only tries over one whole loop count")
    objective: Literal["least p_used_kw"] = "least p_used_kw"


class ChallengeStatus(BaseModel):
    """What a student sees of the challenge: their rank and the best value, no settings."""

    challenge: Challenge | None
    qualifying: int = Field(description="tries of the class that meet the target")
    best_p_used_kw: float | None = Field(description="the least P_used among them, kW")
    your_rank: int | None = Field(description="rank of your best qualifying try (1 = best)")
    your_best_p_used_kw: float | None

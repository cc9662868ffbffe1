"""Lab support: the paper's starred settings as presets, and URL parameters that let a
lecturer preconfigure an embedded dashboard for a lab task.

``http://host:8080/?preset=paper-mpc2&ts=0.5&speed=0.5x`` opens with MPC2, delta 3 mm
and T_s 0.5 s at half speed. Parameters (all optional; a preset first, then the
others on top of it):

========== ===================================================================
preset     one of :data:`LAB_PRESETS` (``paper-pid``, ``paper-mpc1``, ``paper-mpc2``)
controller ``PID+FSA``, ``pid``, ``MPC1``, ``mpc1``, ``MPC2``, ``mpc2``
w1         MPC1 weight W1 in 1/J (0 or 1e-8..1e-2)
w4         PID+FSA weight W4 in N/J (0 or 0.1..1e4)
delta      MPC2 bound in mm (0.5..20)
ts, th     MPC step T_s and horizon T_H in s (0.02..0.5, up to 3)
plant      a plant model (:data:`web.controls.PLANT_KINDS`)
trajectory a trajectory preset's name, or its position in the list from 1
speed      ``0.05x`` .. ``4x``
graphics   ``auto``, ``full`` or ``low``
========== ===================================================================

A value out of range is clamped and a bad one ignored; the session says which.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any
from urllib.parse import parse_qs, urlsplit

from .controls import (
    CONTROLLER_LABELS,
    GRAPHICS,
    PLANT_KINDS,
    SPEEDS,
    TUNING_FIELDS,
    ControlValues,
    format_weight,
)
from .presets import TRAJECTORY_PRESETS

__all__ = ["LabPreset", "LAB_PRESETS", "UrlSettings", "settings_from_url", "LEGEND"]

_UNITS = {"w1": " 1/J", "w4": " N/J", "delta_mm": " mm", "sample_time_s": " s", "horizon_s": " s"}
_NAMES = {"w1": "W1", "w4": "W4", "delta_mm": "delta", "sample_time_s": "T_s", "horizon_s": "T_H"}


@dataclass(frozen=True)
class LabPreset:
    """Settings a lab task starts from: a title and the control values.

    A preset names a controller and its tuning (:data:`web.controls.TUNING_FIELDS`);
    the plant and trajectory of ``values`` are the defaults, set only by a whole preset.
    """

    title: str
    values: ControlValues

    @property
    def named(self) -> tuple[str, ...]:
        """The fields this preset sets: the controller and its tuning."""
        return ("controller",) + TUNING_FIELDS[self.values.controller]

    def applied_to(self, current: ControlValues, whole: bool = False) -> ControlValues:
        """``current`` with what the preset names; ``whole``: every value of the preset
        (the default plant and trajectory too)."""
        if whole:
            return self.values
        return replace(current, **{name: getattr(self.values, name) for name in self.named})

    def summary(self, whole: bool = False) -> str:
        """What applying the preset sets, in the page's units."""
        v = self.values
        tuning = ", ".join(
            f"{_NAMES[n]} {format_weight(getattr(v, n))}{_UNITS[n]}" for n in self.named[1:]
        )
        if whole:
            return f"{v.controller}, {tuning}; plant {v.plant}, trajectory {v.trajectory}"
        return f"{v.controller}, {tuning}; plant and trajectory kept as they were"


# The starred rows of Table 3 of "Energy Optimal Tracking Control with Discrete Fluid
# Power Systems using Model Predictive Control" (the settings of its Fig. 9).
LAB_PRESETS: dict[str, LabPreset] = {
    "paper-pid": LabPreset(
        "PID+FSA, W4 = 75 N/J (paper, starred)", ControlValues(controller="PID+FSA", w4=75.0)
    ),
    "paper-mpc1": LabPreset(
        "MPC1, W1 = 1e-5 1/J (paper, starred)", ControlValues(controller="MPC1", w1=1e-5)
    ),
    "paper-mpc2": LabPreset(
        "MPC2, delta = 3 mm (paper, starred)", ControlValues(controller="MPC2", delta_mm=3.0)
    ),
}

# parameter -> (ControlValues field, low, high, unit); 0 is allowed for the weights.
_NUMBERS = {
    "w1": ("w1", 1e-8, 1e-2, " 1/J"),
    "w4": ("w4", 0.1, 1e4, " N/J"),
    "delta": ("delta_mm", 0.5, 20.0, " mm"),
    "ts": ("sample_time_s", 0.02, 0.5, " s"),
    "th": ("horizon_s", 0.02, 3.0, " s"),
}


@dataclass(frozen=True)
class UrlSettings:
    """What a page address asks for: control values, view and what was not taken."""

    values: ControlValues | None
    speed: str | None
    graphics: str | None
    notes: tuple[str, ...]


def _number(name: str, text: str, notes: list[str]) -> float | None:
    field, low, high, unit = _NUMBERS[name]
    try:
        value = float(text)
    except ValueError:
        notes.append(f"{name}={text[:20]!r} is not a number: ignored")
        return None
    if value == 0.0 and name in ("w1", "w4"):
        return 0.0
    clamped = min(max(value, low), high)
    if clamped != value:
        notes.append(
            f"{name}={value:g}{unit} is outside {low:g}..{high:g}{unit}: set to {clamped:g}{unit}"
        )
    return clamped


def settings_from_url(href: str) -> UrlSettings:
    """The settings the query of ``href`` asks for (None values: nothing asked)."""
    query = {k: v[-1] for k, v in parse_qs(urlsplit(href).query).items()}
    notes: list[str] = []
    values = ControlValues()
    asked = False
    if "preset" in query:
        preset = LAB_PRESETS.get(query["preset"])
        if preset is None:
            notes.append(f"preset={query['preset'][:30]!r} is not one of {list(LAB_PRESETS)}")
        else:
            values, asked = preset.values, True
    if "controller" in query:
        by_kind = {kind: label for label, kind in CONTROLLER_LABELS.items()}
        label = by_kind.get(query["controller"].lower(), query["controller"].upper())
        label = "PID+FSA" if label in ("PID", "PID+FSA") else label
        if label in CONTROLLER_LABELS:
            values, asked = replace(values, controller=label), True
        else:
            notes.append(
                f"controller={query['controller'][:20]!r} is not one of {list(CONTROLLER_LABELS)}"
            )
    for name, (field, *_rest) in _NUMBERS.items():
        if name in query and (number := _number(name, query[name], notes)) is not None:
            changes: dict[str, Any] = {field: number}
            values, asked = replace(values, **changes), True
    if "plant" in query:
        if query["plant"] in PLANT_KINDS:
            values, asked = replace(values, plant=query["plant"]), True
        else:
            notes.append(f"plant={query['plant'][:20]!r} is not one of {list(PLANT_KINDS)}")
    if "trajectory" in query:
        names = list(TRAJECTORY_PRESETS)
        wanted = query["trajectory"]
        name = (
            names[int(wanted) - 1]
            if wanted.isdigit() and 1 <= int(wanted) <= len(names)
            else wanted
        )
        if name in TRAJECTORY_PRESETS:
            values, asked = replace(values, trajectory=name), True
        else:
            notes.append(f"trajectory={wanted[:30]!r}: not a preset (1..{len(names)})")
    speed = query.get("speed")
    if speed is not None and speed not in SPEEDS:
        notes.append(f"speed={speed[:10]!r} is not one of {list(SPEEDS)}")
        speed = None
    graphics = query.get("graphics")
    if graphics is not None and graphics not in GRAPHICS:
        notes.append(f"graphics={graphics[:10]!r} is not one of {list(GRAPHICS)}")
        graphics = None
    return UrlSettings(values if asked else None, speed, graphics, tuple(notes))


LEGEND = """\
**Scene.** Three chambers (p1..p3) in one cylinder drive the mass against the spring,
damper and wall. Valve Vi.j connects chamber i to pressure line j (lines labelled
with their pressure); **green** = open, grey = closed. A chamber's colour is its
pressure (scale beside the cylinder); the red box is the reference position.

**Levels.** Each chamber is on one of 3 lines: 3^3 = 27 force levels, numbered
1..27 in order of increasing force.

**Figures** (since the last change of settings, which the readout names):
e = x_ref - x; e_rms and e_max are its RMS and largest absolute value.
**P_used** is the mean net power drawn from the lines (kW), **E** the energy drawn
since the start (kJ), **N_shift** the number of valve switchings.
"""

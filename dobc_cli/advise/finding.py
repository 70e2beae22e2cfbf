"""Findings: the advisor's unit of advice, its severities and thresholds."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from ..conventions import OUTPUT_NAMES

#: Severity of a finding that asks for attention, and of one that informs.
WARNING, NOTE = "warning", "note"
#: A steady error (tail mean or steady amplitude) above this is a warning [m, rad].
STEADY_ERROR_WARN = 1e-3
#: D and the reference's/disturbance's frequency disagree by more than this (relative) [-].
DETUNE_TOL = 1e-3
#: Observer gain warning thresholds: max |K_ob| [-, SI] and the H2 noise gain [N/m, N m/m].
KOB_WARN = 1e3
NOISE_GAIN_WARN = 1e3
#: Small-angle limit [rad]: sin(a)/a = 1 - a^2/6 is 2 % off at 0.35 rad (20 deg).
SMALL_ANGLE_LIMIT = 0.35


@dataclass(frozen=True)
class Finding:
    """One piece of advice.

    Attributes
    ----------
    code : str
        ``steady-error``, ``omega-detuned``, ``d-roots``, ``observer-gain``, ``yaw-unstable``,
        ``tilt-unstable``, ``linear-validity``, ``margins``, ``stability`` or
        ``plausibility``.
    severity : str
        ``"warning"`` or ``"note"``.
    message : str
        One line for a human.
    predicted : Mapping
        The numbers the finding predicts (JSON-able: floats, None, str, lists, mappings).
    """

    code: str
    severity: str
    message: str
    predicted: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "predicted", MappingProxyType(dict(self.predicted)))

    def as_dict(self) -> dict:
        """Plain-dict form (``code, severity, message, predicted``), non-finite floats None."""
        return {"code": self.code, "severity": self.severity, "message": self.message,
                "predicted": _plain(self.predicted)}


def _plain(v):
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def _axes(vals) -> dict[str, float]:
    return {a: float(v) for a, v in zip(OUTPUT_NAMES, vals, strict=True)}


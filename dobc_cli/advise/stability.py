"""``margins``: the loop broken at the plant input."""

from __future__ import annotations

import numpy as np

from ..conventions import INPUT_NAMES
from ..design import Design
from ..robustness import LoopSystem
from ..scenario import Scenario
from .finding import NOTE, WARNING, Finding
from .margins import LoopFrequencyResponse, disk_margin, loop_at_input, siso_margins


def margins(scenario: Scenario, design: Design, sys: LoopSystem,
            resp: LoopFrequencyResponse | None = None) -> Finding:
    """``margins``: loop broken at the plant input, per channel and all at once."""
    resp = loop_at_input(sys, design.Ts) if resp is None else resp
    pred = {}
    for j, c in enumerate(INPUT_NAMES):
        pred[c] = siso_margins(resp.omega, resp.channel[j])
    # All inputs at once: unstructured balanced disk margin, 1 / max sigma_max(S - I/2).
    S = np.linalg.inv(np.eye(4) + resp.mimo)
    sv = np.linalg.svd(S - 0.5 * np.eye(4), compute_uv=False)[:, 0]
    pred["all"] = disk_margin(resp.omega, sv)
    worst = min(INPUT_NAMES, key=lambda c: pred[c]["disk_margin"])
    w = pred[worst]
    al = pred["all"]
    warn = al["disk_margin"] < 0.3 or any(pred[c]["disk_margin"] < 0.3 for c in INPUT_NAMES)
    per = ", ".join(f"{c} {pred[c]['disk_margin']:.3g}" for c in INPUT_NAMES)
    msg = (f"at the plant input, disk margins {per}; smallest on {worst}: "
           f"+-{w['disk_gm_db']:.3g} dB / +-{w['disk_pm_deg']:.3g} deg at {w['w_disk']:.3g} "
           f"rad/s (GM {w['gm_db']:.3g} dB at {w['w_gm']:.3g} rad/s, PM {w['pm_deg']:.3g} deg "
           f"at {w['w_pm']:.3g} rad/s); all inputs at once {al['disk_margin']:.3g} "
           f"(+-{al['disk_gm_db']:.3g} dB, +-{al['disk_pm_deg']:.3g} deg at "
           f"{al['w_disk']:.3g} rad/s)" + (" -- below 0.3: fragile" if warn else ""))
    return Finding("margins", WARNING if warn else NOTE, msg, pred)


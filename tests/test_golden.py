"""Every shipped config flies as the single-flight kernel before the shared loop body did, bit
for bit, alone and in a batch (issue 25.2).

tests/golden/flights.json holds SHA-256 digests of each flight's prepared inputs and kernel
outputs, generated from the kernel of commit d25b13d by tests/golden/make_golden.py (which says
how). The inputs are compared first, so that a mismatch says whether the preparation (NumPy,
SciPy on this machine) or the loop changed. Each flight is flown alone (batch of one, the
single-flight path) and in a batch of four copies of itself, which runs the RK4 in lanes
(core.loop.LANE_MIN).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "golden"))
import make_golden  # noqa: E402

GOLDEN = json.loads((HERE / "golden" / "flights.json").read_text())
SCENARIOS = dict(make_golden.flights())
BATCH_OUTPUTS = {"x": "x", "x_hat": "x_hat", "y": "y", "u": "u", "v_hat": "v_hat",
                 "sat": "saturated", "y_meas": "y_meas", "wrench": "wrench"}


def test_the_golden_data_covers_every_shipped_config():
    names = {k.rsplit(":", 1)[0] for k in GOLDEN}
    assert names == set(SCENARIOS)
    for name, sc in SCENARIOS.items():
        for c in sc.controllers:
            assert f"{name}:{c}" in GOLDEN


@pytest.mark.parametrize("key", sorted(GOLDEN))
def test_flight_equals_the_golden_kernel_alone_and_batched(key):
    from dobc_cli.core.batch import run_batch
    from dobc_cli.core.simulation import prepare, run_loop_full
    from dobc_cli.design import design_for

    name, ctrl = key.rsplit(":", 1)
    sc = SCENARIOS[name]
    want = GOLDEN[key]
    inp = prepare(sc, design_for(sc), ctrl)
    got_in = make_golden.input_values(inp)
    assert got_in == want["inputs"], "the prepared inputs differ (not the loop)"
    outs = run_loop_full(inp)
    got = {k: make_golden.digest(np.asarray(v))
           for k, v in zip(make_golden.OUTPUTS, outs, strict=True)}
    assert got == want["outputs"]
    res = run_batch([inp] * 4)
    for b in range(4):
        assert int(res.status[b]) == (want["status"] != 0)
        for k, field in BATCH_OUTPUTS.items():
            a = getattr(res, field)[b]
            if k == "y" and want["status"] != 0:  # run_batch sets y at the divergent sample
                a = a.copy()
                a[want["step"]] = np.nan
            assert make_golden.digest(a) == want["outputs"][k], (b, k)

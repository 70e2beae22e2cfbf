"""Generate tests/golden/flights.json: SHA-256 digests of single-flight kernel outputs.

The golden data pins the single-flight results bit for bit, so that the shared loop body of
single and batched flights (issue 25.2) can be shown to fly every shipped config exactly as
the kernel before it did. Generated from the kernel of commit 215b60d (before the change); the
configs added since (wind_ltr, tune_*) from the shared loop body, every earlier entry unchanged:

    PYTHONPATH=<checkout> python tests/golden/make_golden.py tests/golden/flights.json

For every config in configs/ and experiments/paper/ (seeds dropped: its own disturbance.seed)
and every controller it lists, plus variants that switch on each plant, sensor, motor, frame
and yaw option (VARIANTS), the digest of each prepared input (so a mismatch says whether the
inputs or the loop changed) and of each output array of run_loop_full, and the status.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

#: (name, base config, overrides): every option of the loop at least once, on short flights.
VARIANTS = [
    ("rotors_nl", "configs/conic_nonlinear.yaml", ["plant.rotors.enabled=true"]),
    ("rotors_lin", "configs/conic.yaml", ["plant.rotors.enabled=true"]),
    ("motors_nl", "configs/conic_nonlinear.yaml",
     ["plant.motors.time_constant=0.03", "plant.motors.rate_limit=2000"]),
    ("motors_lin", "configs/conic.yaml", ["plant.motors.time_constant=0.03"]),
    ("motors_rotors_nl", "configs/wind.yaml",
     ["plant.motors.time_constant=0.02", "plant.rotors.enabled=true"]),
    ("heading_nl", "configs/spiral_nonlinear.yaml",
     ["controller.frame=heading", "trajectory.yaw={mode: rate, value: 0.3}"]),
    ("heading_face", "configs/line_nonlinear.yaml",
     ["controller.frame=heading", "trajectory.yaw={mode: face_velocity}"]),
    ("sensors_rate", "configs/wind.yaml",
     ["sensors.rate_divider=3", "sensors.delay=2", "sensors.noise.position=0.001",
      "sensors.bias.yaw=0.01"]),
    ("full_nl", "configs/wind.yaml",
     ["plant.motors.time_constant=0.02", "controller.frame=heading",
      "sensors.noise.position=0.0005", "sensors.delay=1", "trajectory.yaw={mode: rate, "
      "value: 0.2}"]),
    ("yaw_lin", "configs/line.yaml", ["trajectory.yaw=0.4", "trajectory.yaw_rate=0.1"]),
]


def digest(a: np.ndarray) -> str:
    a = np.ascontiguousarray(a)
    return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()
                          ).hexdigest()[:32]


def input_values(inp: object) -> dict[str, str]:
    """Digests of the prepared inputs as the loop reads them: a one-row ``meas_noise`` (perfect
    sensors; one row serves every sample, LoopInputs) is digested as its N+1 rows."""
    out = {}
    for k in INPUTS:
        a = np.asarray(getattr(inp, k))
        if k == "meas_noise" and a.shape[0] == 1:
            a = np.broadcast_to(a, (inp.r.shape[0], a.shape[1]))
        out[k] = digest(a)
    return out


def flights() -> list[tuple[str, object]]:
    from dobc_cli.scenario import load_scenario

    out = []
    for d in ("configs", "experiments/paper"):
        for p in sorted((ROOT / d).glob("*.yaml")):
            out.append((f"{d}/{p.name}", load_scenario(p, ["seeds=null"])))
    for name, base, sets in VARIANTS:
        out.append((name, load_scenario(ROOT / base, ["seeds=null", *sets])))
    return out


INPUTS = ("Ad", "Bd", "Ed", "du0", "params", "K", "A", "B", "Kob", "r", "v", "wind", "x0",
          "xhat0", "limits", "rotor", "pid", "nominal", "rdot", "motor", "meas_noise")
OUTPUTS = ("x", "x_hat", "y", "u", "v_hat", "status", "step", "sat", "y_meas", "wrench")


def record(scenario: object, controller: str) -> dict:
    from dobc_cli.core.simulation import prepare, run_loop_full
    from dobc_cli.design import design_for

    inp = prepare(scenario, design_for(scenario), controller)
    outs = run_loop_full(inp)
    rec = {"inputs": input_values(inp),
           "outputs": {k: digest(np.asarray(v)) for k, v in zip(OUTPUTS, outs, strict=True)},
           "status": int(outs[5]), "step": int(outs[6])}
    return rec


def main(path: str) -> None:
    data = {}
    for name, sc in flights():
        for ctrl in sc.controllers:
            data[f"{name}:{ctrl}"] = record(sc, ctrl)
            print(name, ctrl, data[f"{name}:{ctrl}"]["status"], flush=True)
    Path(path).write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main(sys.argv[1])

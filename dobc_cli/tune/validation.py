"""Validation on unseen seeds, and ``best.yaml``.

The best trial's scenario, with ``seeds`` set to the validation seeds, is written as
``best.yaml``; validation is exactly ``run_scenario(<best.yaml>, write=False)`` -- the same
function ``dobc run best.yaml`` calls, the same realisations (the ``uncertainty`` draws are a
function of each seed, applied by every multi-seed run) -- so ``dobc run best.yaml`` reproduces
the reported validation statistics bit for bit. Each controller's untuned baseline (the
scenario as written, every controller it lists plus the tuned one) flies the same seeds.
"""

from __future__ import annotations

import json
from typing import Any

import yaml

from ..scenario import Scenario, validate_data

__all__ = ["baseline_scenario", "best_scenario", "best_yaml", "validate"]


def _seeds_update(data: dict, seeds: tuple[int, ...]) -> None:
    """Set the realisations of a raw scenario: a count from ``disturbance.seed`` when the seeds
    are consecutive, else the list."""
    if len(seeds) > 1 and seeds == tuple(range(seeds[0], seeds[0] + len(seeds))):
        data["disturbance"]["seed"] = seeds[0]
        data["seeds"] = len(seeds)
    else:
        data["seeds"] = list(seeds)


def best_scenario(scenario: Scenario, values: dict[str, Any], seeds: tuple[int, ...]
                  ) -> Scenario:
    """The runnable scenario of a trial's values flying ``seeds`` (the tuned controller)."""
    from .space import base_data, trial_data

    data = trial_data(base_data(scenario), scenario.tune.parameters, values)
    data["name"] = f"{scenario.name}_best"
    data["output"] = {"directory": None}
    _seeds_update(data, seeds)
    return validate_data(data, source="best.yaml")


def baseline_scenario(scenario: Scenario, seeds: tuple[int, ...]) -> Scenario:
    """The untuned scenario (every controller it lists, and the tuned one) flying ``seeds``."""
    data = scenario.model_dump(mode="json")
    ctrls = list(dict.fromkeys([*scenario.controllers, scenario.tune.controller]))
    data.update(tune=None, expect={}, controllers=ctrls, name=f"{scenario.name}_baseline",
                output={"directory": None})
    _seeds_update(data, seeds)
    return validate_data(data, source="baseline")


def _stats(sc: Scenario) -> dict[str, dict[str, float]]:
    """Statistics per controller of a scenario with seeds: what ``dobc run`` reports."""
    from ..runner import run_scenario

    return run_scenario(sc, write=False).montecarlo.statistics()


def validate(scenario: Scenario, values: dict[str, Any] | None, seeds: tuple[int, ...]
             ) -> dict[str, dict[str, float]]:
    """Statistics on ``seeds`` of the tuned design (``tuned <c>``; not when ``values`` is
    None: no trial completed) and of each controller's untuned baseline (``<c> (untuned)``)."""
    ctrl = scenario.tune.controller
    out = {}
    if values is not None:
        out[f"tuned {ctrl}"] = _stats(best_scenario(scenario, values, seeds))[ctrl]
    for c, st in _stats(baseline_scenario(scenario, seeds)).items():
        out[f"{c} (untuned)"] = st
    return out


def best_yaml(scenario: Scenario, best: Scenario, number: int, config: str,
              validation: dict[str, float] | None) -> str:
    """``best.yaml``: a header saying where it came from and what it measured, then the
    resolved scenario."""
    tn = scenario.tune
    obj = tn.objective.name
    lines = [f"# dobc tune: trial {number} of {config} (controller {tn.controller}), the best "
             f"{obj}.",
             "# `dobc run best.yaml` flies the validation seeds below and reproduces:"]
    if validation:
        from ..metrics import metric_unit
        from ..scenario import split_statistic

        names = dict.fromkeys([obj, "p50_tail_max_xyz", "p95_tail_max_xyz"])
        shown = ", ".join(f"{k} {validation.get(k, float('nan')):.6g} "
                          f"{metric_unit(split_statistic(k)[1])}" for k in names)
        lines.append(f"#   divergence_rate {validation['divergence_rate']:.6g} (95 % "
                     f"[{validation['divergence_rate_low']:.4g}, "
                     f"{validation['divergence_rate_high']:.4g}]), {shown}")
    else:
        lines[-1] = "# `dobc run best.yaml` flies the tuning seeds (no validation_seeds given)."
    # Only what differs from the defaults, if that reads back as the same scenario.
    compact = json.loads(json.dumps(best.model_dump(mode="json", exclude_defaults=True)))
    try:
        same = validate_data(json.loads(json.dumps(compact))) == best
    except Exception:  # noqa: BLE001 - then the full dump
        same = False
    data = compact if same else best.model_dump(mode="json")
    return "\n".join(lines) + "\n" + yaml.safe_dump(data, sort_keys=False)

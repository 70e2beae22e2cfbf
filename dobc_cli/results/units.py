"""Units of scenario parameters, read from the schema: the ``[unit]`` of each field's description.

Sweep and robustness axes are dotted scenario paths (``plant.mass``); their labels carry the
unit the schema documents for that field (``plant.mass [kg]``), so no second table of parameter
units exists. Metric units live in :data:`dobc_cli.metrics.METRIC_UNITS`.
"""

from __future__ import annotations

import re
import typing
from functools import lru_cache

_BRACKET = re.compile(r"\[([^\]]+)\]")


def _models_of(annotation: object) -> list[type]:
    """The pydantic model classes an annotation may hold (unions and Optionals unpacked)."""
    from pydantic import BaseModel

    out: list[type] = []
    stack = [annotation]
    while stack:
        a = stack.pop()
        if isinstance(a, type) and issubclass(a, BaseModel):
            out.append(a)
        else:
            stack.extend(typing.get_args(a))
    return out


@lru_cache(maxsize=256)
def parameter_unit(path: str) -> str:
    """The unit of a scenario value by dotted path, e.g. ``"kg"`` for ``plant.mass``.

    Vector components (``plant.inertia.0``) have the vector's unit. Returns ``""`` when the
    schema documents none (or the path is not a schema field).
    """
    from ..scenario import Scenario

    models: list[type] = [Scenario]
    unit = ""
    for part in path.split("."):
        if part.isdigit():
            continue
        field = None
        for m in models:
            field = m.model_fields.get(part)
            if field is not None:
                break
        if field is None:
            return ""
        found = _BRACKET.search(field.description or "")
        unit = found.group(1) if found else ""
        models = _models_of(field.annotation)
    return unit


def parameter_label(path: str) -> str:
    """``"path [unit]"`` for an axis or column of a scenario value (``path`` alone if unitless
    in the schema)."""
    unit = parameter_unit(path)
    return f"{path} [{unit}]" if unit else path

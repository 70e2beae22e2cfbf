"""The API's check that an argument is a validated scenario (see :mod:`dobc_cli.argcheck`)."""

from __future__ import annotations

import os
from typing import Any

from ..errors import ConfigError
from .schema import Scenario


def need_scenario(fn: str, v: Any) -> None:
    """``v`` is a validated :class:`~dobc_cli.scenario.Scenario`, else one ConfigError."""
    if not isinstance(v, Scenario):
        hint = " (load the file first: dobc_cli.load_scenario(path))" if isinstance(
            v, (str, os.PathLike)) else ""
        kind = "None" if v is None else type(v).__name__
        raise ConfigError(f"{fn}: scenario must be a Scenario, got {kind}{hint}")

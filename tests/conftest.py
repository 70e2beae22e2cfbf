"""Shared fixtures: scenarios built from plain dicts (no files unless a test needs one)."""

from __future__ import annotations

import matplotlib
import pytest

matplotlib.use("Agg")

from dobc_cli.scenario import Scenario  # noqa: E402


def make(data: dict | None = None) -> Scenario:
    """Validate a scenario dict (the paper preset when empty)."""
    return Scenario.model_validate(data or {})


@pytest.fixture
def paper() -> Scenario:
    return make()

"""Shared fixtures: scenarios built from plain dicts (no files unless a test needs one)."""

from __future__ import annotations

import os

import matplotlib
import pytest

matplotlib.use("Agg")
# Tests write nothing outside tmp_path: the on-disk design cache is off (subprocesses inherit
# this); tests/test_design.py turns it on in a temporary directory.
os.environ["DOBC_DESIGN_CACHE"] = "0"

from dobc_cli.scenario import Scenario  # noqa: E402


def make(data: dict | None = None) -> Scenario:
    """Validate a scenario dict (the paper preset when empty)."""
    return Scenario.model_validate(data or {})


@pytest.fixture
def paper() -> Scenario:
    return make()

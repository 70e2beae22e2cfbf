"""Code runs only when the user says so: the consent check for plug-ins named by a scenario.

A scenario file received from someone else must never run code silently: a plug-in given as
a file or a module is refused (one line naming what would be executed, exit 2, before any
output) unless the user passes ``--allow-plugins`` or sets ``DOBC_ALLOW_PLUGINS=1``. Entry
points of installed packages and dobc's built-ins (``se3``) need no consent.
"""

from __future__ import annotations

import os

from ..errors import ConfigError
from .loading import CONSENT_ENV, needs_consent, parse


def consented(flag: bool) -> bool:
    """The flag, or ``DOBC_ALLOW_PLUGINS=1`` in the environment."""
    return flag or os.environ.get(CONSENT_ENV, "").strip() == "1"


def require_consent(scenario, allow: bool, source: str = "") -> None:
    """Refuse ``scenario`` when it names a file or module plug-in and ``allow`` is False.

    Raises
    ------
    ConfigError
        ``<source>: plugins.<name>: would execute <file> ...``: one line, for exit 2.
    """
    if consented(allow):
        return
    for name, entry in scenario.plugins.items():
        if needs_consent(entry.plugin):
            where = f"{source}: " if source else ""
            raise ConfigError(f"{where}plugins.{name}: refusing to execute "
                              f"{parse(entry.plugin).executes} named by the scenario; pass "
                              f"--allow-plugins (or set {CONSENT_ENV}=1) to run it")

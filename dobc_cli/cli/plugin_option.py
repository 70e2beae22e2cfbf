"""The ``--allow-plugins`` option of run, check and sweep, and its check (docs/plugins.md).

A scenario that names a plug-in file or module is refused, one line and exit 2 before
anything is written, unless the user passes ``--allow-plugins`` or sets
``DOBC_ALLOW_PLUGINS=1`` (:mod:`dobc_cli.plugins.consent`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

AllowPluginsOpt = Annotated[bool, typer.Option(
    "--allow-plugins", help="Run the controller plug-ins (Python files or modules) the "
    "scenario names; without it such a scenario is refused (exit 2). Also "
    "DOBC_ALLOW_PLUGINS=1. Installed entry points need no flag.")]


def refuse_unless_allowed(scenario, allow: bool, source: Path | str = "", *,
                          load: bool = False) -> None:
    """Raise the one-line ConfigError of :func:`dobc_cli.plugins.consent.require_consent`;
    with ``load``, then also build each plug-in once (it loads and takes its ``params``), so
    a broken one is an input error before anything is flown or written."""
    if not scenario.plugins:
        return
    from ..plugins.consent import require_consent

    require_consent(scenario, allow, str(source))
    if load:
        from ..errors import ConfigError
        from ..plugins.harness import build

        for name in scenario.plugins:
            try:
                build(scenario, name)
            except ConfigError as e:
                raise ConfigError(f"{source}: {e}" if source else str(e)) from None


def refuse_files_unless_allowed(files, allow: bool, overrides=(), *, load: bool = False
                                ) -> None:
    """The same for scenario files (``check``, ``sweep``): each that loads is checked; a file
    that does not load is left to the command's own error."""
    from ..errors import ConfigError
    from ..scenario import load_scenario

    for f in files:
        try:
            sc = load_scenario(f, overrides)
        except ConfigError:
            continue
        refuse_unless_allowed(sc, allow, f, load=load)

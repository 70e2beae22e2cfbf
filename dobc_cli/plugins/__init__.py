"""Controller plug-ins: user control laws flown beside dobc, pid and lqr (docs/plugins.md).

- :mod:`.interface` -- :class:`ControllerPlugin` (the Protocol), :class:`Observation`,
  :class:`Context`;
- :mod:`.loading` -- ``file.py:Class``, ``package.module:Class``, entry points of the group
  ``dobc.controllers``, dobc's built-ins (``se3``);
- :mod:`.consent` -- the refusal of code named by a scenario without ``--allow-plugins``;
- :mod:`.harness` -- the flight: a Python loop over ``step(obs)``, the plant compiled;
- :mod:`.se3` -- the geometric SE(3) tracking controller (Lee, Leok & McClamroch 2010).

:func:`fly` is the one door the runner, the Monte Carlo and the sweep use: a built-in name
goes to :func:`dobc_cli.core.simulation.simulate`, a plug-in's to the harness.

May import: the foundations (``errors``, ``conventions``), the scenario, the design and the
core (whose per-sample helpers the harness compiles in); never the writers, the orchestration
or the command line (``--allow-plugins`` lives in :mod:`dobc_cli.cli.plugin_option`).
"""

from __future__ import annotations

from .interface import Context, ControllerPlugin, Observation

__all__ = ["Context", "ControllerPlugin", "Observation", "fly"]


def fly(scenario, design, controller: str):
    """One flight of ``controller`` (a built-in or a plug-in of ``scenario``): a SimResult."""
    if controller in scenario.plugins:
        from .harness import fly_plugin

        return fly_plugin(scenario, design, controller)
    from ..core.simulation import simulate

    return simulate(scenario, design, controller)

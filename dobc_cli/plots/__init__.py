"""Figures: every PNG dobc writes (matplotlib, Agg backend, written atomically).

``factory`` (the one figure factory and PNG writer), ``flight`` (one run's flights),
``advice`` (the advisor's loop and sensitivity figures), ``sweep`` (sweep heatmaps and curves),
``robustness`` (the spectral-radius map).

May import: the foundations, the scenario, the numerics (for labels and the quantities drawn)
and ``results.units``; never the orchestration (runner, sweep driver) or the command line.
matplotlib is imported inside these modules only, so a command that draws nothing never loads it.
"""

"""Scenario files: the schema, loading with ``--set`` overrides, and one-line error messages.

``dobc_cli.scenario`` is the import surface; the work is split by job:

- :mod:`.schema`: the pydantic models (:class:`Scenario` and its sections), frozen, SI units;
- :mod:`.loading`: YAML reading (safe loader, node budget, line of every key), ``--set``
  overrides, :func:`load_scenario`;
- :mod:`.paths`: raw mappings by dotted path (:func:`set_path`, :func:`lookup`);
- :mod:`.messages`: pydantic errors turned into ``file:line: yaml.path: problem (got value)``.

Imports run one way: ``paths`` <- ``messages`` <- ``schema`` <- ``loading``. Two more modules
are about the scenario language and are imported on their own (not from here):
:mod:`.schema_export` (the JSON Schema and the Markdown reference) and :mod:`.starter` (the
starter files of ``dobc init``); :mod:`.couplings` reads which fields each cross-field check of
the schema reads (for the sweep planner).

May import: the foundations (errors, conventions, safe_yaml, outpaths, dryden, reference_file)
and pydantic, yaml; never the numerics, writers, orchestration or the command line.
"""

from __future__ import annotations

from ..conventions import CONTROLLERS, INPUT_NAMES, OUTPUT_NAMES, STATE_NAMES, ControllerName
from .loading import (
    MAX_FILE_BYTES,
    MAX_YAML_NODES,
    SourceMap,
    apply_overrides,
    load_scenario,
    load_with_source,
    locate,
    parse_override,
    validate_data,
)
from .paths import lookup, set_path
from .schema import (
    AIRSPEED_FLOOR,
    DIVERGENCE_RATE,
    MAX_STEPS,
    SEVERITY_W20,
    STATISTICS,
    Bound,
    Conic,
    Controller,
    DesignModel,
    DesignSpec,
    Disturbance,
    DSpec,
    Expect,
    Figure8,
    FileTrajectory,
    Hover,
    InitialState,
    Limits,
    Line,
    LQISpec,
    MatrixSpec,
    MetricsSpec,
    Motors,
    ObserverSpec,
    Output,
    PIDGains,
    Plant,
    QoBlocks,
    Range,
    Rotors,
    Scenario,
    SeedBlock,
    SensorBias,
    SensorNoise,
    Sensors,
    Spiral,
    Step,
    Sweep,
    SweepParameter,
    Trajectory,
    Tune,
    TuneConstraints,
    TuneObjective,
    TuneParameter,
    Uncertainty,
    Vehicle,
    Waypoints,
    Wind,
    YawSpec,
    check_bound_names,
    check_metric_names,
    matrix_from_spec,
    metric_names,
    split_statistic,
)

__all__ = [
    "AIRSPEED_FLOOR", "DIVERGENCE_RATE", "SEVERITY_W20", "STATISTICS", "check_bound_names",
    "split_statistic", "CONTROLLERS", "INPUT_NAMES", "MAX_FILE_BYTES", "MAX_STEPS",
    "MAX_YAML_NODES", "OUTPUT_NAMES",
    "STATE_NAMES", "Bound", "Conic", "Controller", "ControllerName", "DSpec", "DesignSpec",
    "DesignModel", "ObserverSpec", "QoBlocks", "LQISpec",
    "Disturbance", "Expect", "Figure8", "FileTrajectory", "Hover", "InitialState", "Limits",
    "Line", "MatrixSpec", "MetricsSpec", "Motors", "Output", "PIDGains", "Plant", "Range",
    "Rotors", "Scenario", "SensorBias", "SensorNoise", "Sensors", "SourceMap", "Spiral", "Step",
    "SeedBlock", "Sweep", "SweepParameter", "Tune", "TuneConstraints", "TuneObjective",
    "TuneParameter", "Uncertainty", "Trajectory", "Vehicle", "Waypoints", "Wind", "YawSpec",
    "apply_overrides", "check_metric_names", "load_scenario", "load_with_source", "locate",
    "lookup", "matrix_from_spec", "metric_names", "parse_override", "set_path", "validate_data",
]

"""The scenario language as data: its JSON Schema and its Markdown reference.

Both are generated from the pydantic models of :mod:`dobc_cli.scenario`, so neither can drift
from what ``dobc validate`` accepts: the schema is pydantic's ``model_json_schema`` (validation
mode: what a file may contain) with a ``$id``, a title and a stable key order; the reference
(``docs/scenario-reference.md``) is a rendering of that schema. The committed copies at the
repository root are rewritten by ``python experiments/make_scenario_reference.py``.

The schema admits everything the validator admits that a JSON-Schema validator can express
(scalar-or-matrix weights, a number for four channels, sweep sections, ``expect`` maps keyed by
metric names) and rejects unknown keys (``extra="forbid"`` is ``additionalProperties: false``).
Cross-field rules (``mass`` or ``mass_scale``, ``steps`` or ``duration``, weight definiteness)
are the validator's alone: a file the schema accepts may still fail ``dobc validate``.
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import Any

from pydantic import BaseModel
from pydantic.json_schema import GenerateJsonSchema, NoDefault

#: Where the committed schema and reference live, relative to the repository root.
SCHEMA_FILE = "dobc.schema.json"
REFERENCE_FILE = "docs/scenario-reference.md"
#: The command that rewrites both (and the editor hints of the shipped scenarios).
REGENERATE = "python experiments/make_scenario_reference.py"
SCHEMA_ID = "urn:dobc:scenario"
DIALECT = "https://json-schema.org/draft/2020-12/schema"
TITLE = "dobc scenario"
HINT_PREFIX = "# yaml-language-server: $schema="


class _Generator(GenerateJsonSchema):
    """pydantic's generator, with the defaults of ``default_factory`` fields that are plain
    values (``{}``); a section's default is its own keys' defaults, so none is written."""

    def get_default_value(self, schema: Any) -> Any:
        factory = schema.get("default_factory")
        if factory is not None and not schema.get("default_factory_takes_data"):
            value = factory()
            return NoDefault if isinstance(value, BaseModel) else value
        return super().get_default_value(schema)


def _tidy(node: Any) -> Any:
    """Editors that speak JSON Schema draft 7 ignore ``prefixItems``: a tuple whose items all
    have one schema also gets it as ``items`` (which 2020-12 applies to none: maxItems)."""
    if isinstance(node, list):
        return [_tidy(v) for v in node]
    if not isinstance(node, dict):
        return node
    out = {k: _tidy(v) for k, v in node.items()}
    prefix = out.get("prefixItems")
    if prefix and "items" not in out and all(p == prefix[0] for p in prefix):
        out = dict(sorted({**out, "items": prefix[0]}.items()))
    return out


def scenario_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a scenario file.

    Returns
    -------
    dict
        ``$schema``, ``$id``, ``title``, ``$comment``, ``description`` first, then pydantic's
        schema of :class:`~dobc_cli.scenario.Scenario` (keywords sorted, properties in field
        order, ``$defs`` sorted by name).
    """
    from .schema import Scenario

    raw = _tidy(Scenario.model_json_schema(schema_generator=_Generator))
    defs = raw.pop("$defs", {})
    raw.pop("title", None)
    head = {
        "$schema": DIALECT,
        "$id": SCHEMA_ID,
        "title": TITLE,
        "$comment": f"Generated from dobc's pydantic models by '{REGENERATE}' (the same as "
        "'dobc schema'); do not edit by hand.",
        "description": raw.pop("description", ""),
    }
    return {**head, **raw, "$defs": dict(sorted(defs.items()))}


def schema_text() -> str:
    """:func:`scenario_schema` as the text of ``dobc.schema.json`` (2-space indent, final
    newline): the same bytes on every run for the same models."""
    return json.dumps(scenario_schema(), indent=2, ensure_ascii=False) + "\n"


def editor_hint(scenario: Path, schema: Path) -> str:
    """The ``# yaml-language-server: $schema=...`` line for a scenario file: the schema's path
    relative to the scenario's directory, with forward slashes."""
    rel = os.path.relpath(Path(schema).resolve(), Path(scenario).resolve().parent)
    return HINT_PREFIX + Path(rel).as_posix()


# --------------------------------------------------------------------------------------------
# The Markdown reference: a rendering of the schema
# --------------------------------------------------------------------------------------------

_PLURAL = {"number": "numbers", "integer": "integers", "string": "strings", "boolean": "booleans",
           "any": "values", "mapping": "mappings", "null": "nulls"}
_UNIT = re.compile(r"\[([-A-Za-z0-9/^ ,.]+)\]")


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^a-z0-9 _-]", "", heading.lower()).replace(" ", "-")


def _flow(v: Any) -> str:
    """A value as YAML flow text (what a user would type)."""
    if v is None:
        return "null"
    if v == "":
        return "''"
    if v is True or v is False:
        return "true" if v else "false"
    if isinstance(v, float):
        s = repr(v)
        # PyYAML (YAML 1.1) reads 1e-05 as a string; 1.0e-05 is a float everywhere.
        return s.replace("e", ".0e", 1) if "e" in s and "." not in s else s
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_flow(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_flow(x)}" for k, x in v.items()) + "}"
    return str(v)


def _number(v: float) -> str:
    if isinstance(v, float) and math.isclose(v, math.pi):
        return "pi"
    if isinstance(v, float) and math.isclose(v, math.pi / 2):
        return "pi/2"
    return _flow(v)


def _units(description: str) -> str:
    """The units written in brackets in a description (``[kg]``, ``[N m]``), in order."""
    found: list[str] = []
    for u in _UNIT.findall(description):
        if ".." in u or not (re.search(r"[A-Za-z]", u) or u.strip() == "-"):
            continue  # a list such as [0, 0, 0], not a unit
        if u not in found:
            found.append(u)
    return ", ".join(found)


def _lookup(data: Any, dotted: str) -> Any:
    for k in dotted.split("."):
        data = data.get(k) if isinstance(data, dict) else None
    return data


def _label(heading: str) -> str:
    """A heading's dotted path as code: ``plant.limits`` or ``trajectory`` (type: hover)."""
    path, sep, rest = heading.partition(" (")
    return heading if " " in path else f"`{path}`" + (f" ({rest}" if sep else "")


def _escape(text: str) -> str:
    """A docstring's text as Markdown: reST roles and double backticks become code spans, and
    a ``<`` that would open an HTML tag (``<name>``) is escaped outside them."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"`\1`", text).replace("``", "`")
    parts = re.split(r"(`+[^`]*`+)", text)
    return "".join(p if p.startswith("`") else re.sub(r"<(?=[A-Za-z/!?])", "&lt;", p)
                   for p in parts)


class _Renderer:
    """Walks the schema depth first; one table per section, a heading per dotted path."""

    def __init__(self, schema: dict[str, Any], metric_names: list[str],
                 preset: dict[str, Any]) -> None:
        self.defs = schema["$defs"]
        self.metric_names = metric_names
        self.preset = preset  # the resolved defaults, for the sections' own defaults
        self.out: list[str] = []
        self.headings: dict[int, str] = {}  # id of a $def -> the heading that shows it

    def deref(self, s: dict[str, Any]) -> dict[str, Any]:
        ref = s.get("$ref")
        return self.defs[ref.rsplit("/", 1)[1]] if ref else s

    # -- what a property is ------------------------------------------------------------

    def sections(self, path: str, s: dict[str, Any]) -> list[tuple[str, dict[str, Any], str]]:
        """The sub-sections a property opens: ``(heading, object schema, note)``."""
        if "$ref" in s:
            return [(path, self.deref(s), "")]
        if "oneOf" in s and "discriminator" in s:
            tag = s["discriminator"]["propertyName"]
            return [(f"{path} ({tag}: {self.deref(v)['properties'][tag]['const']})",
                     self.deref(v), tag) for v in s["oneOf"]]
        members = s.get("anyOf", [])
        refs = [m for m in members if "$ref" in m]
        # A section or null, or a section or a plain value (trajectory.yaw: a number or a
        # mapping).
        if len(refs) == 1:
            return [(path, self.deref(refs[0]), "")]
        extra = s.get("additionalProperties")
        if isinstance(extra, dict) and "$ref" in extra:
            key = "<metric>" if "propertyNames" in s and "enum" in s["propertyNames"] else "<key>"
            return [(f"{path}.{key}", self.deref(extra), "")]
        items = s.get("items")
        if s.get("type") == "array" and isinstance(items, dict) and "$ref" in items:
            return [(f"{path}[]", self.deref(items), "")]
        return []

    def type_of(self, s: dict[str, Any]) -> str:
        if "$ref" in s:
            return "mapping"
        if "const" in s:
            return f"`{_flow(s['const'])}`"
        if "oneOf" in s:
            return " or ".join(self.type_of(m) for m in s["oneOf"])
        if "anyOf" in s:
            return " or ".join(dict.fromkeys(self.type_of(m) for m in s["anyOf"]))
        t = s.get("type")
        if t == "array":
            if "prefixItems" in s:
                kinds = [self.type_of(p) for p in s["prefixItems"]]
                if len(set(kinds)) == 1:
                    return f"{len(kinds)} {_PLURAL.get(kinds[0], kinds[0])}"
                return "[" + ", ".join(kinds) + "]"
            inner = self.type_of(s.get("items", {}))
            return f"list of {_PLURAL.get(inner, inner)}"
        if t == "object":
            return "mapping"
        return t if isinstance(t, str) else "any"

    def allowed(self, s: dict[str, Any]) -> list[str]:
        out: list[str] = []
        for m in (s.get("anyOf") or s.get("oneOf") or []):
            out += [a for a in self.allowed(m) if a not in out]
        if s.get("enum") == self.metric_names:
            out.append("metric names ([list](#metric-names))")
        elif "enum" in s:
            out.append(", ".join(f"`{_flow(e)}`" for e in s["enum"]))
        for key, sym in (("minimum", ">="), ("exclusiveMinimum", ">"), ("maximum", "<="),
                         ("exclusiveMaximum", "<")):
            if key in s:
                out.append(f"{sym} {_number(s[key])}")
        if "pattern" in s:
            out.append(f"pattern `{s['pattern']}`")
        if "minLength" in s or "maxLength" in s:
            out.append(f"length {s.get('minLength', 0)}..{s.get('maxLength', 'any')}")
        if s.get("type") == "array" and "prefixItems" not in s and "minItems" in s:
            out.append(f"at least {s['minItems']} item(s)")
        if s.get("uniqueItems"):
            out.append("no repeats")
        items = [*s.get("prefixItems", [])] or ([s["items"]] if isinstance(s.get("items"), dict)
                                                and "$ref" not in s["items"] else [])
        for a in dict.fromkeys(a for i in items for a in self.allowed(i)):
            if a not in out:
                out.append(a if s.get("type") != "array" or a.startswith("`") else f"each {a}")
        if "propertyNames" in s:
            out.append("keys: " + "; ".join(self.allowed(s["propertyNames"])))
        values = s.get("additionalProperties")
        if isinstance(values, dict) and "$ref" not in values:
            out.append("values: " + ("; ".join(self.allowed(values)) or self.type_of(values)))
        return out

    # -- output ------------------------------------------------------------------------

    def row(self, key: str, path: str, s: dict[str, Any], required: bool,
            links: list[str]) -> str:
        target = self.deref(s) if "$ref" in s else s
        desc = s.get("description") or target.get("description", "")
        typ = self.type_of(s)
        if "default" in s:
            default = f"`{_flow(s['default'])}`"
        elif required:
            default = "*required*"
        elif "discriminator" in s:
            tag = s["discriminator"]["propertyName"]
            default = f"`{tag}: {_flow(_lookup(self.preset, path)[tag])}`, its keys' defaults"
        else:
            default = "its keys' defaults"
        if "discriminator" in s:
            typ = f"section, by `{s['discriminator']['propertyName']}`"
        elif links and typ == "mapping":
            typ = "section"
        if links:
            typ += ": " + ", ".join(f"[{_label(h)}](#{_anchor(h)})" for h in links)
        cells = [f"`{key}`", typ, default, _units(desc),
                 "; ".join(self.allowed(s)), _escape(" ".join(desc.split()))]
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

    def section(self, heading: str, obj: dict[str, Any], level: int, prefix: str,
                tag: str = "") -> None:
        """One heading and table; ``prefix`` is the dotted path of its keys ('' at the top)."""
        self.headings[id(obj)] = heading
        self.out += [f"{'#' * level} {_label(heading)}", ""]
        if obj.get("description"):
            self.out += [_escape(" ".join(obj["description"].split())), ""]
        from ..conventions import CONTROLLERS

        props = dict(obj.get("properties", {}))
        if tag:  # the discriminator first
            props = {tag: props.pop(tag), **props}
        required = set(obj.get("required", []))
        nested: list[tuple[str, dict[str, Any], str]] = []
        self.out += ["| key | type | default | unit | allowed | description |",
                     "|---|---|---|---|---|---|"]
        opened = {key: self.sections(f"{prefix}.{key}" if prefix else key, s)
                  for key, s in props.items()}
        for key, s in props.items():
            path = f"{prefix}.{key}" if prefix else key
            subs, links = [], []
            for h, sub, t in opened[key]:
                shared = [k for k, o in opened.items() if any(x is sub for _, x, _ in o)]
                if len(shared) > 1:  # expect.dobc, expect.pid, ...: one heading for all
                    what = "controller" if set(shared) <= set(CONTROLLERS) else "key"
                    h = h.replace(f"{path}.", f"{prefix}.<{what}>.", 1)
                # A model used in several places (a bound) is shown once and linked to.
                seen = self.headings.get(id(sub))
                if seen is None:
                    self.headings[id(sub)] = h
                    subs.append((h, sub, t))
                links.append(seen or h)
            nested += subs
            self.out.append(self.row(key, path, s, key in required, links))
        self.out.append("")
        if tag:
            self.example(prefix, obj, tag)
        for h, sub, t in nested:
            self.section(h, sub, min(level + 1, 4) if prefix else 2, h.split(" (", 1)[0], t)

    def example(self, path: str, obj: dict[str, Any], tag: str) -> None:
        import yaml

        value = {tag: obj["properties"][tag]["const"]}
        # A key with an example (a required one, or one of several alternatives) shows it.
        value.update({k: s["examples"][0] if "examples" in s else s["default"]
                      for k, s in obj["properties"].items() if "default" in s or "examples" in s})
        shown = any("examples" in s for s in obj["properties"].values())
        head = ("Example (every key at its default, or at its example):" if shown else
                "Example (every key at its default):")
        text = yaml.safe_dump({path: value}, sort_keys=False, default_flow_style=None)
        self.out += [head, "", "```yaml", text.rstrip(), "```", ""]


def reference_markdown() -> str:
    """The text of ``docs/scenario-reference.md``: every section and key of a scenario file
    (type, default, unit, allowed values, description), an example per trajectory type, the
    metric names and the complete preset, all read from :func:`scenario_schema`."""
    import yaml

    from .schema import Scenario, metric_names

    schema = scenario_schema()
    preset = Scenario().model_dump(mode="json")
    r = _Renderer(schema, list(metric_names()), preset)
    r.out += [
        "# Scenario reference",
        "",
        f"<!-- Generated by '{REGENERATE}' from the models in dobc_cli/scenario/schema.py; "
        "do not edit by hand. -->",
        "",
        "A scenario is a YAML mapping of the sections below. Every key is optional unless "
        "marked *required*; an absent key takes its default (the paper's preset), and an "
        "unknown key is an error. Quantities are SI, in the units given. The same "
        f"description is available to editors as a JSON Schema, [`{SCHEMA_FILE}`]"
        f"(../{SCHEMA_FILE}) (also printed by `dobc schema`): add the line "
        f"`{HINT_PREFIX}<path to {SCHEMA_FILE}>` at the top of a scenario for completion, hover "
        "help and checks as you type. `dobc init NAME` writes a commented starter scenario.",
        "",
        "Some rules span several keys and are checked by `dobc validate` only, not by the "
        "schema: an explicit `plant.mass` (`inertia`, `drag`) and its `*_scale` are not both "
        "given; `design.steps` or `design.duration`, not both; weights have the right shape "
        "and definiteness; `wind.enabled` needs `scale_lengths` and `intensities`, or "
        "`altitude` and `w20`; `expect` bounds only for controllers that run; a sweep path "
        "names an existing section.",
        "",
    ]
    r.section("Top level", schema, 2, "")
    r.out += ["## Metric names", "",
              "The keys of the `expect.<controller>` mappings and the entries of "
              "`sweep.metrics`:", "",
              ", ".join(f"`{n}`" for n in r.metric_names), ""]
    r.out += ["## Every default", "",
              "The resolved scenario of an almost empty file (`name: scenario`), as dobc "
              "stores it in `config.yaml`:", "", "```yaml",
              yaml.safe_dump(preset, sort_keys=False, default_flow_style=None).rstrip(),
              "```", ""]
    return "\n".join(r.out)


# --------------------------------------------------------------------------------------------
# The repository's generated files
# --------------------------------------------------------------------------------------------

#: Directories whose ``*.yaml`` files (recursively) are shipped scenarios.
SCENARIO_DIRS = ("configs", "experiments")


def with_hint(text: str, hint: str) -> str:
    """``text`` with ``hint`` as its first line (replacing an older hint there)."""
    first, sep, rest = text.partition("\n")
    return f"{hint}\n{rest if first.startswith(HINT_PREFIX) else text}" if sep or first else \
        f"{hint}\n"


def expected_files(root: Path) -> dict[Path, str]:
    """Every generated file of a checkout and the text it must have.

    Parameters
    ----------
    root : Path
        The repository root.

    Returns
    -------
    dict
        ``dobc.schema.json``, ``docs/scenario-reference.md``, and each shipped scenario
        (``configs/``, ``experiments/``) with its editor hint as the first line.
    """
    root = Path(root)
    out = {root / SCHEMA_FILE: schema_text(), root / REFERENCE_FILE: reference_markdown()}
    for d in SCENARIO_DIRS:
        for f in sorted((root / d).rglob("*.yaml")):
            out[f] = with_hint(f.read_text(encoding="utf-8"), editor_hint(f, root / SCHEMA_FILE))
    return out


def stale_files(root: Path) -> list[Path]:
    """The generated files of a checkout that are missing or differ from what the models give
    (empty: up to date)."""
    return [p for p, text in expected_files(root).items()
            if not p.is_file() or p.read_text(encoding="utf-8") != text]

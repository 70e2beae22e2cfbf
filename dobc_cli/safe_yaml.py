"""Reading untrusted YAML without surprises: bounded bytes, bounded structure, YAML 1.2 numbers.

Three guards, so that no input reaches an unbounded read or recursion:

- :func:`read_capped` reads a scenario only from a regular file and at most ``cap`` bytes,
  counting the bytes it reads (``st_size`` is 0 for a character device and a FIFO, whose reads
  never end or block);
- :class:`GuardedLoader` refuses, before recursing into it, a collection nested deeper than
  :data:`MAX_YAML_DEPTH` and an alias inside the node it names (a recursive alias), at its line;
- :func:`yaml11_surprise` names a plain scalar that YAML 1.1 (PyYAML) reads differently from
  YAML 1.2: ``0144`` (octal 100, decimal 144 in 1.2), ``1:40`` (base-60 100, a string in 1.2),
  ``0b101`` (binary 5, a string in 1.2). Such a value is an error, not a silent 100.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import yaml

from .errors import ConfigError

#: Deepest nesting of sequences and mappings accepted (a scenario needs fewer than 10 levels).
MAX_YAML_DEPTH = 64


class YamlLineError(ConfigError):
    """A structural problem at a known line (reported as ``file:line: ...``)."""

    def __init__(self, line: int, message: str) -> None:
        super().__init__(message)
        self.line = line


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISDIR, "a directory")):
        if test(mode):
            return name
    return "not a regular file"


def read_capped(path: Path, cap: int) -> bytes:
    """The bytes of a regular file of at most ``cap`` bytes.

    Raises
    ------
    ConfigError
        No such file, a directory, not a regular file (device, FIFO, socket: refused before
        reading), unreadable, or more than ``cap`` bytes (counted while reading).
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read ({e.strerror or e})") from None
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"{path}: is a directory, expected a scenario file (.yaml)")
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"{path}: {_kind(st.st_mode)}, not a regular file; a scenario is read "
                          "only from a regular file")
    try:
        # O_NONBLOCK: should the path be swapped for a FIFO after the stat, open does not block.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except OSError as e:
        raise ConfigError(f"{path}: cannot read ({e.strerror or e})") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise ConfigError(f"{path}: not a regular file; a scenario is read only from a "
                              "regular file")
        chunks, n = [], 0
        while True:
            b = os.read(fd, 1 << 16)
            if not b:
                break
            n += len(b)
            if n > cap:
                raise ConfigError(f"{path}: more than {cap} bytes; a scenario file is at most "
                                  f"{cap} bytes")
            chunks.append(b)
    except OSError as e:
        raise ConfigError(f"{path}: cannot read ({e.strerror or e})") from None
    finally:
        os.close(fd)
    return b"".join(chunks)


class GuardedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with a nesting budget checked before each recursive step.

    The composer recurses once per level of nesting, so a document nested thousands of levels
    deep ends in a RecursionError; here a collection deeper than :data:`MAX_YAML_DEPTH` is
    refused before it is composed, and an alias inside the node it names (which would make the
    node tree a cycle) is refused where it appears. The size of the tree once aliases are
    expanded (an alias bomb) is counted by the caller's walk over the composed tree.
    """

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._open: list[str | None] = []  # anchors of the collections being composed

    def compose_node(self, parent: yaml.Node | None, index: object) -> yaml.Node:
        ev = self.peek_event()
        line = ev.start_mark.line + 1 if ev.start_mark else 0
        if isinstance(ev, yaml.AliasEvent):
            if ev.anchor in self._open:
                raise YamlLineError(line, f"YAML error: alias *{ev.anchor} is inside the node "
                                    f"&{ev.anchor} it refers to (a recursive alias)")
            return super().compose_node(parent, index)
        if not isinstance(ev, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            return super().compose_node(parent, index)
        if len(self._open) >= MAX_YAML_DEPTH:
            raise YamlLineError(line, depth_message())
        self._open.append(ev.anchor)
        try:
            return super().compose_node(parent, index)
        finally:
            self._open.pop()


def depth_message() -> str:
    """The one message for nesting past :data:`MAX_YAML_DEPTH` (written or through aliases)."""
    return f"YAML error: nested more than {MAX_YAML_DEPTH} levels deep (a scenario needs fewer " \
        "than 10)"


_OCTAL = re.compile(r"[-+]?0[0-7_]+")
_BASE60 = re.compile(r"[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+(?:\.[0-9_]*)?")
_BINARY = re.compile(r"[-+]?0b[0-1_]+")


#: Longest integer literal read (an int64 seed has 19 digits; Python refuses to convert more
#: than 4300 digits and would raise inside the YAML constructor).
MAX_INT_DIGITS = 100
#: Tags of data a scenario never holds: bytes, sets (unordered: ``controllers`` is ordered),
#: ordered pairs.
_NOT_PLAIN = {"tag:yaml.org,2002:binary": "!!binary", "tag:yaml.org,2002:set": "!!set",
              "tag:yaml.org,2002:omap": "!!omap", "tag:yaml.org,2002:pairs": "!!pairs"}


def node_problem(node: yaml.Node) -> str:
    """What is wrong with one composed node of a scenario (else empty): a tag that builds
    something other than plain data, an integer literal too long to read, or a YAML 1.1
    number (:func:`yaml11_surprise`)."""
    if node.tag in _NOT_PLAIN:
        return (f"the tag {_NOT_PLAIN[node.tag]} builds no plain data (a scenario holds only "
                "mappings, lists, strings, numbers, booleans and null)")
    if isinstance(node, yaml.ScalarNode) and node.tag == "tag:yaml.org,2002:int":
        digits = sum(c.isdigit() for c in node.value)
        if digits > MAX_INT_DIGITS:
            return f"an integer of {digits} digits; at most {MAX_INT_DIGITS}"
    return yaml11_surprise(node)


def yaml11_surprise(node: yaml.Node) -> str:
    """What a plain scalar means in YAML 1.1 versus YAML 1.2, if they differ (else empty).

    Only numbers whose YAML 1.1 reading (the one PyYAML applies) differs from YAML 1.2's are
    named; a quoted scalar is a string in both and never reported.
    """
    if not isinstance(node, yaml.ScalarNode) or node.style is not None:
        return ""
    text = node.value
    if node.tag == "tag:yaml.org,2002:int":
        if _OCTAL.fullmatch(text) and text.strip("+-0_"):
            v = yaml.safe_load(text)
            dec = int(text.replace("_", ""), 10)
            return (f"octal {v} in YAML 1.1 (dobc's loader) but decimal {dec} in YAML 1.2; "
                    f"write {dec}, or {v} if octal was meant")
        if _BINARY.fullmatch(text):
            v = yaml.safe_load(text)
            return f"binary {v} in YAML 1.1 (dobc's loader) but a string in YAML 1.2; write {v}"
    if node.tag in ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float") \
            and _BASE60.fullmatch(text):
        v = yaml.safe_load(text)
        return (f"base-60 {v} in YAML 1.1 (dobc's loader) but a string in YAML 1.2; write {v}, "
                "or quote it if text was meant")
    return ""

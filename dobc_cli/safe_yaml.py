"""Reading untrusted YAML without surprises: bounded bytes, bounded structure, YAML 1.2 numbers.

Three guards run before the (recursive) PyYAML composer and constructor see a document:

- :func:`read_capped` reads a scenario only from a regular file and at most ``cap`` bytes,
  counting the bytes it reads (``st_size`` is 0 for a character device and a FIFO, whose reads
  never end or block);
- :func:`check_structure` walks the parser's *event* stream (the parser is a state machine, it
  does not recurse) and refuses, at the line where the budget is crossed, nesting deeper than
  :data:`MAX_YAML_DEPTH`, a document whose aliases expand to more than ``max_nodes`` nodes (an
  alias bomb) and an alias inside the node it names (a recursive alias);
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


def check_structure(text: str, max_nodes: int, max_depth: int = MAX_YAML_DEPTH) -> None:
    """Refuse deep nesting, alias bombs and recursive aliases before anything is composed.

    Every node counts once per place it appears once aliases are expanded, so the count is the
    size of the constructed data. Parse errors are left to the composer (raised unchanged).

    Raises
    ------
    YamlLineError
        At the line of the event that crosses a budget.
    """
    loader = yaml.SafeLoader(text)
    # Per open collection: [anchor, expanded size, start depth, deepest expanded depth].
    stack: list[list] = []
    sizes: dict[str, int] = {}
    heights: dict[str, int] = {}
    total = 0

    def add(n: int, reach: int, line: int) -> None:
        nonlocal total
        total += n
        if total > max_nodes:
            raise YamlLineError(line, f"YAML error: the document expands to more than "
                                f"{max_nodes} nodes (an alias bomb?)")
        if reach > max_depth:
            raise YamlLineError(line, f"YAML error: nested more than {max_depth} levels deep "
                                "(a scenario needs fewer than 10)")
        if stack:
            stack[-1][1] += n
            stack[-1][3] = max(stack[-1][3], reach)

    try:
        while loader.check_event():
            ev = loader.get_event()
            line = ev.start_mark.line + 1 if ev.start_mark else 0
            depth = len(stack)
            if isinstance(ev, yaml.AliasEvent):
                if any(f[0] == ev.anchor for f in stack):
                    raise YamlLineError(line, f"YAML error: alias *{ev.anchor} is inside the "
                                        f"node &{ev.anchor} it refers to (a recursive alias)")
                if ev.anchor in sizes:  # an undefined alias is the composer's error
                    add(sizes[ev.anchor], depth + heights[ev.anchor], line)
            elif isinstance(ev, yaml.ScalarEvent):
                add(1, depth, line)
                if ev.anchor is not None:
                    sizes[ev.anchor], heights[ev.anchor] = 1, 0
            elif isinstance(ev, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
                add(1, depth, line)
                stack.append([ev.anchor, 1, depth, depth])
                if depth + 1 > max_depth:
                    raise YamlLineError(line, f"YAML error: nested more than {max_depth} "
                                        "levels deep (a scenario needs fewer than 10)")
            elif isinstance(ev, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                anchor, size, start, reach = stack.pop()
                if anchor is not None:
                    sizes[anchor], heights[anchor] = size, reach - start
                if stack:  # the collection's own node was counted at its start
                    stack[-1][1] += size - 1
                    stack[-1][3] = max(stack[-1][3], reach)
    except yaml.YAMLError:
        return  # reported, with its line, by the composer
    finally:
        loader.dispose()


_OCTAL = re.compile(r"[-+]?0[0-7_]+")
_BASE60 = re.compile(r"[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+(?:\.[0-9_]*)?")
_BINARY = re.compile(r"[-+]?0b[0-1_]+")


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

"""Which fields each cross-field check of the schema reads, read from the checks' own code.

The sweep planner validates each swept value on its own unless a cross-field check joins
parameters (:func:`dobc_cli.sweep.plan.coupled_groups`); the groups of fields a check reads
together come from here, derived from the validator's source, so a new validator needs no
second entry anywhere (issue 25).

How a check is read (static, over every branch, so it over-approximates and never forgets):
the function's source is parsed (``inspect.getsource``, ``ast``) and every read of the model's
data is collected: ``self.a.b`` in an ``after`` validator or a method, ``data.get("a")`` and
``data["a"]`` in a ``before`` validator, ``info.data`` in a field validator, through local
aliases (``tr = self.trajectory``) and ``getattr(self, name)`` with a literal name. A property
or method of a model (``self.duration``, ``self.expect.controllers()``) is read in turn, its
reads prefixed by where it was called. Two patterns split a check into groups: a ``for`` over a
literal tuple of constants (``for value, scale in (("mass", "mass_scale"), ...)``: one group
per element)
and a ``for`` over the items of the model's own data whose body reads only the item (a check
of each field on its own: no group). The partition is taken only when the loop body neither
breaks, returns, nor sets a name read after it.

Anything it cannot follow is read as the whole model: ``self`` passed to a function, a
``getattr`` with a computed name, an unknown attribute, a source that cannot be read. That
couples every field beneath the model: correct, only slower to plan.
"""

from __future__ import annotations

import ast
import inspect
import textwrap
import typing
from functools import cache
from typing import Any

from pydantic import BaseModel

#: Field groups of one check: dotted paths relative to the model; ``()`` no cross-field read;
#: ``None`` unknown (every field beneath the model is read together).
Groups = tuple[tuple[str, ...], ...] | None

_Path = tuple[str, ...]
_INFO = ("<info>",)  # marker of a field validator's ValidationInfo


def _models(annotation: Any) -> list[type[BaseModel]]:
    """The models a field's annotation admits (through unions, Optional, Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for a in typing.get_args(annotation) for m in _models(a)]


def _classes(cls: type[BaseModel], path: _Path) -> list[type[BaseModel]]:
    """The models the data at ``path`` below ``cls`` can be (empty: not a model)."""
    now = [cls]
    for part in path:
        now = [m for c in now if part in c.model_fields
               for m in _models(c.model_fields[part].annotation)]
    return list(dict.fromkeys(now))


def _member(classes: list[type[BaseModel]], name: str) -> Any:
    """The function behind a property or method ``name`` the schema defines on these models
    (not pydantic's own), or None."""
    for c in classes:
        for k in c.__mro__:
            if k is BaseModel or not (isinstance(k, type) and issubclass(k, BaseModel)):
                continue
            v = vars(k).get(name)
            if isinstance(v, property):
                return v.fget
            if inspect.isfunction(v):
                return v
            if v is not None and hasattr(v, "func") and inspect.isfunction(v.func):
                return v.func  # functools.cached_property
    return None


def _function_ast(func: Any) -> ast.FunctionDef | None:
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(func)))
    except (OSError, TypeError, SyntaxError):
        return None
    node = tree.body[0] if tree.body else None
    return node if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) else None


def _stops(body: list[ast.stmt], in_loop: bool = False) -> bool:
    """Whether a loop body can end its loop early: a ``return``, or a ``break`` that is not
    inside a nested loop (nested functions aside)."""
    for st in body:
        for n in _walk_local(st):
            if isinstance(n, ast.Return):
                return True
            if isinstance(n, ast.Break) and not _in_nested_loop(st, n):
                return True
    return False


def _walk_local(node: ast.AST):
    """``ast.walk`` without descending into nested functions, lambdas and classes."""
    stack = [node]
    while stack:
        n = stack.pop()
        yield n
        for c in ast.iter_child_nodes(n):
            if not isinstance(c, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda,
                                  ast.ClassDef)):
                stack.append(c)


def _in_nested_loop(top: ast.AST, target: ast.AST) -> bool:
    """Whether ``target`` sits inside a loop within ``top`` (``top`` itself included)."""
    for n in _walk_local(top):
        if isinstance(n, (ast.For, ast.While, ast.AsyncFor)) and any(
                x is target for x in _walk_local(n)):
            return True
    return False


def _names(nodes: list[ast.AST], ctx: type) -> set[str]:
    return {n.id for root in nodes for n in ast.walk(root)
            if isinstance(n, ast.Name) and isinstance(n.ctx, ctx)}


class _Reader:
    """The reads of one function of ``cls`` (see the module docstring)."""

    def __init__(self, cls: type[BaseModel], fn: ast.FunctionDef, roots: dict[str, bool]):
        self.cls, self.fn = cls, fn
        # name -> {(path, raw)}: the data a local name stands for (raw: a dict, not a model)
        self.env: dict[str, set[tuple[_Path, bool]]] = {n: {((), raw)} for n, raw in
                                                        roots.items()}
        self.consts: dict[str, set[str]] = {}
        self.info: set[str] = set()
        self.current: set[_Path] = set()
        self.parts: list[set[_Path]] = []
        self.whole = False

    # --- results ---------------------------------------------------------------------------

    def read(self, path: _Path) -> None:
        if path:
            self.current.add(path)
        else:
            self.whole = True

    def groups(self) -> list[set[_Path]] | None:
        self.block(self.fn.body)
        if self.whole:
            return None
        if self.parts:
            return [self.current | p for p in self.parts if self.current | p]
        return [self.current] if self.current else []

    # --- expressions -----------------------------------------------------------------------

    def denote(self, node: ast.AST | None) -> set[tuple[_Path, bool]]:
        """The data an expression stands for, recording what it reads on the way."""
        if node is None:
            return set()
        if isinstance(node, ast.Name):
            return set(self.env.get(node.id, ()))
        if isinstance(node, ast.Attribute):
            if isinstance(node.value, ast.Name) and node.value.id in self.info \
                    and node.attr == "data":
                return {((), True)}
            return self.attribute(self.denote(node.value), node.attr)
        if isinstance(node, ast.Subscript):
            base = self.denote(node.value)
            key = node.slice.value if isinstance(node.slice, ast.Constant) else None
            self.use(node.slice)
            out = set()
            for p, raw in base:
                if raw and isinstance(key, str):
                    out.add(((*p, key), True))
                else:
                    self.read(p)
            return out
        if isinstance(node, ast.Call):
            return self.call(node)
        if isinstance(node, ast.IfExp):
            self.use(node.test)
            return self.denote(node.body) | self.denote(node.orelse)
        if isinstance(node, ast.BoolOp):
            return set().union(*(self.denote(v) for v in node.values))
        if isinstance(node, ast.NamedExpr):
            d = self.denote(node.value)
            self.env[node.target.id] = d
            return d
        if isinstance(node, ast.Dict):
            # {**data, "k": v}: a copy of the data (what it stands for), with keys set
            out = set()
            for k, v in zip(node.keys, node.values, strict=True):
                if k is None:
                    out |= {(p, True) for p, _ in self.denote(v)}
                else:
                    self.use(k)
                    self.use(v)
            return out
        if isinstance(node, (ast.Lambda, ast.FunctionDef)):
            return set()
        if isinstance(node, (ast.ListComp, ast.SetComp, ast.GeneratorExp, ast.DictComp)):
            for gen in node.generators:
                self.use(gen.iter)
                for name in _names([gen.target], ast.Store):
                    self.env.pop(name, None)
                    self.consts.pop(name, None)
                for cond in gen.ifs:
                    self.use(cond)
            for part in ((node.key, node.value) if isinstance(node, ast.DictComp)
                         else (node.elt,)):
                self.use(part)
            return set()
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.expr):
                self.use(child)
        return set()

    def use(self, node: ast.AST | None) -> None:
        """An expression whose value is used: it reads all the data it stands for."""
        self.read_all(self.denote(node), roots=True)

    def read_all(self, denoted: set[tuple[_Path, bool]], *, roots: bool) -> None:
        for p, _ in denoted:
            if p or roots:
                self.read(p)

    def attribute(self, base: set[tuple[_Path, bool]], attr: str) -> set[tuple[_Path, bool]]:
        out = set()
        for p, raw in base:
            classes = [] if raw else _classes(self.cls, p)
            if any(attr in c.model_fields for c in classes):
                out.add(((*p, attr), False))
                continue
            fn = _member(classes, attr)
            reads = member_reads(tuple(classes), attr) if fn is not None else None
            if reads is None:
                self.read(p)
            else:
                for r in reads:
                    self.read((*p, *r))
        return out

    def call(self, node: ast.Call) -> set[tuple[_Path, bool]]:
        f = node.func
        args = node.args
        if isinstance(f, ast.Name) and f.id == "getattr" and len(args) >= 2:
            base = self.denote(args[0])
            names = ({args[1].value} if isinstance(args[1], ast.Constant)
                     and isinstance(args[1].value, str) else
                     self.consts.get(args[1].id) if isinstance(args[1], ast.Name) else None)
            for a in args[2:]:
                self.use(a)
            if not names:
                self.read_all(base, roots=True)
                return set()
            return set().union(*(self.attribute(base, n) for n in names))
        if isinstance(f, ast.Name) and f.id == "dict" and len(args) == 1 and not node.keywords:
            return {(p, True) for p, _ in self.denote(args[0])}  # a copy of the data
        if isinstance(f, ast.Name) and f.id == "isinstance" and args:
            # The kind of the model's own input (a dict?) is not a cross-field read.
            self.read_all(self.denote(args[0]), roots=False)
            for a in args[1:]:
                self.use(a)
            return set()
        if isinstance(f, ast.Attribute) and f.attr == "get" and args and \
                isinstance(args[0], ast.Constant) and isinstance(args[0].value, str):
            base = self.denote(f.value)
            for a in args[1:]:
                self.use(a)
            out = set()
            for p, raw in base:
                if raw:
                    out.add(((*p, args[0].value), True))
                else:
                    self.read(p)
            return out
        if isinstance(f, ast.Attribute):
            base = self.denote(f.value)
            if any(raw for _, raw in base):  # dict methods (items, keys, ...): the whole dict
                self.read_all({d for d in base if d[1]}, roots=True)
                base = {d for d in base if not d[1]}
            self.attribute(base, f.attr)
        else:
            self.use(f)
        for a in args:
            self.use(a.value if isinstance(a, ast.Starred) else a)
        for k in node.keywords:
            self.use(k.value)
        return set()

    # --- statements ------------------------------------------------------------------------

    def block(self, body: list[ast.stmt]) -> None:
        for st in body:
            self.statement(st)

    def bind(self, target: ast.AST, value: ast.AST | None,
             denoted: set[tuple[_Path, bool]] | None = None) -> None:
        if isinstance(target, ast.Name):
            if isinstance(value, ast.Constant) and isinstance(value.value, str):
                self.consts[target.id] = {value.value}
                self.env.pop(target.id, None)
                return
            self.consts.pop(target.id, None)
            self.env[target.id] = self.denote(value) if denoted is None else denoted
            return
        if isinstance(target, (ast.Tuple, ast.List)) and isinstance(value, (ast.Tuple, ast.List)) \
                and len(target.elts) == len(value.elts):
            for t, v in zip(target.elts, value.elts, strict=True):
                self.bind(t, v)
            return
        if value is not None:
            self.use(value)
        for name in _names([target], ast.Store):
            self.env.pop(name, None)
            self.consts.pop(name, None)
        if not isinstance(target, (ast.Name, ast.Tuple, ast.List)):
            self.use(target)  # self.x[i] = ... reads nothing new; keeps attribute reads

    def statement(self, st: ast.stmt) -> None:
        if isinstance(st, ast.Assign):
            if len(st.targets) == 1:
                self.bind(st.targets[0], st.value)
            else:
                d = self.denote(st.value)
                for t in st.targets:
                    self.bind(t, None, d)
        elif isinstance(st, (ast.AugAssign, ast.AnnAssign)):
            self.use(st.value)
        elif isinstance(st, ast.Return):
            self.read_all(self.denote(st.value), roots=False)
        elif isinstance(st, ast.For):
            self.loop(st)
        elif isinstance(st, (ast.If, ast.While)):
            self.use(st.test)
            self.block(st.body)
            self.block(st.orelse)
        elif isinstance(st, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Import,
                             ast.ImportFrom, ast.Pass, ast.Break, ast.Continue, ast.Global,
                             ast.Nonlocal)):
            return
        else:
            for child in ast.iter_child_nodes(st):
                if isinstance(child, ast.expr):
                    self.use(child)
                elif isinstance(child, ast.stmt):
                    self.statement(child)
                elif isinstance(child, (ast.ExceptHandler, ast.withitem, ast.match_case)):
                    for sub in ast.iter_child_nodes(child):
                        if isinstance(sub, ast.expr):
                            self.use(sub)
                        elif isinstance(sub, ast.stmt):
                            self.statement(sub)

    def partitionable(self, st: ast.For) -> bool:
        if _stops(st.body) or st.orelse:
            return False
        inside = _names(st.body, ast.Store) - _names([st.target], ast.Store)
        mine = {id(n) for n in ast.walk(st)}
        outside = {n.id for n in ast.walk(self.fn) if isinstance(n, ast.Name)
                   and isinstance(n.ctx, ast.Load) and id(n) not in mine}
        return not (inside & outside)

    def loop(self, st: ast.For) -> None:
        it = st.iter
        literal = isinstance(it, (ast.Tuple, ast.List)) and all(
            isinstance(n, ast.Constant) for e in it.elts for n in ast.walk(e)
            if isinstance(n, ast.expr) and not isinstance(n, (ast.Tuple, ast.List)))
        items = (isinstance(it, ast.Call) and isinstance(it.func, ast.Attribute)
                 and it.func.attr in ("items", "keys", "values") and not it.args
                 and any(p == () for p, _ in self.denote_quiet(it.func.value))) or \
            any(p == () for p, _ in self.denote_quiet(it))
        if (literal or items) and self.partitionable(st):
            outer = self.current
            for elt in (it.elts if literal else [None]):
                self.current = set()
                if literal:
                    self.bind(st.target, elt)
                else:
                    self.bind(st.target, None, set())
                self.block(st.body)
                part = self.current
                if not literal and part:  # some field of the data with other reads
                    self.whole = True
                self.parts.append(part)
            self.current = outer
            return
        self.use(it)
        self.bind(st.target, None, set())
        self.block(st.body)
        self.block(st.orelse)

    def denote_quiet(self, node: ast.AST) -> set[tuple[_Path, bool]]:
        """What a plain name or attribute chain stands for, recording nothing."""
        if isinstance(node, ast.Name):
            return set(self.env.get(node.id, ()))
        return set()


def _roots(fn: ast.FunctionDef, mode: str) -> tuple[dict[str, bool], set[str]]:
    """The names that hold the model's data (and ValidationInfo) in a check of this mode."""
    args = [a.arg for a in fn.args.posonlyargs + fn.args.args]
    if mode == "after":  # def check(self)
        return ({args[0]: False} if args else {}), set()
    if mode == "field":  # def check(cls, v, info)
        return {}, set(args[2:3])
    data = args[1] if len(args) > 1 and args[0] == "cls" else (args[0] if args else None)
    return ({data: True} if data else {}), set()


def _reads(cls: type[BaseModel], func: Any, mode: str) -> list[set[_Path]] | None:
    fn = _function_ast(func)
    if fn is None:
        return None
    roots, info = _roots(fn, mode)
    r = _Reader(cls, fn, roots)
    r.info = info
    try:
        return r.groups()
    except Exception:  # a construct this reader does not know: every field, not a crash
        return None


_ACTIVE: set[tuple] = set()


@cache
def member_reads(classes: tuple[type[BaseModel], ...], name: str) -> tuple[_Path, ...] | None:
    """Paths (relative to the model) a property or method of these models reads; None if
    it cannot be told (or it calls itself back)."""
    key = (classes, name)
    if key in _ACTIVE:
        return None
    _ACTIVE.add(key)
    try:
        out: set[_Path] = set()
        for c in classes:
            func = _member([c], name)
            if func is None:
                continue
            groups = _reads(c, func, "after")
            if groups is None:
                return None
            out.update(*groups)
        return tuple(sorted(out))
    finally:
        _ACTIVE.discard(key)


def _dotted(groups: list[set[_Path]] | None) -> Groups:
    if groups is None:
        return None
    return tuple(tuple(sorted(".".join(p) for p in g)) for g in groups)


@cache
def cross_field_checks(cls: type[BaseModel]) -> tuple[tuple[str, Groups], ...]:
    """Every check of ``cls`` that reads several fields: ``(name, field groups)``.

    Model validators (before, after, wrap) with the groups of fields they read together, and
    field validators that read other fields through ``info.data`` (with the fields they
    validate). A check that reads one field at a time is listed with ``()``.
    """
    decs = cls.__pydantic_decorators__
    out: list[tuple[str, Groups]] = []
    for name, dec in decs.model_validators.items():
        mode = "after" if dec.info.mode == "after" else "before"
        out.append((name, _dotted(_reads(cls, dec.func, mode))))
    for name, dec in decs.field_validators.items():
        groups = _reads(cls, dec.func, "field")
        if groups == []:
            continue  # reads only the value it validates
        fields = {(f,) for f in dec.info.fields}
        out.append((name, None if groups is None else
                    _dotted([fields | g for g in groups])))
    return tuple(out)


def couplings(root: type[BaseModel]) -> dict[tuple[str, str], Groups]:
    """The derived table: ``(model name, check name) -> field groups`` for every model
    reachable from ``root`` (for documentation and tests; the planner asks per model)."""
    seen: list[type[BaseModel]] = []
    stack = [root]
    while stack:
        c = stack.pop()
        if c in seen:
            continue
        seen.append(c)
        for f in c.model_fields.values():
            stack.extend(_models(f.annotation))
    return {(c.__name__, name): groups for c in seen for name, groups in cross_field_checks(c)}

"""A check's data flow, read from its source: which fields decide each place it can fail.

The reader behind :mod:`dobc_cli.scenario.couplings` (which states the rules and gives the
table). It knows ``ast`` and nothing of the schema: the fields and members of a model come from
the :class:`Schema` it is handed.
"""

from __future__ import annotations

import ast
import inspect
import textwrap
from typing import Any, Protocol

from pydantic import BaseModel

_Path = tuple[str, ...]


class Schema(Protocol):
    """What the reader asks of the models whose data it follows."""

    def classes(self, path: _Path) -> tuple[type[BaseModel], ...]:
        """The models the data at ``path`` can be (empty: not a model)."""

    def member_reads(self, classes: tuple[type[BaseModel], ...], name: str
                     ) -> tuple[_Path, ...] | None:
        """Paths (relative to the model) the value of property or method ``name`` depends
        on; None if it is no member of these models or cannot be told."""


def _function_ast(func: Any) -> ast.FunctionDef | None:
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(func)))
    except (OSError, TypeError, SyntaxError):
        return None
    node = tree.body[0] if tree.body else None
    return node if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) else None


_EACH: _Path = ("<each field>",)  # the current field of a loop over the model's own items
_MAX_DEPTH = 6
_Den = set  # {(path, raw)}: the data an expression stands for (raw: a dict, not a model)


class _Flow:
    """One function's data flow (see the module docstring).

    ``emitted`` collects, for every place the function can fail (a ``raise``, an ``assert``, a
    failure ``return`` of a problem-returning helper, a value a ``before`` validator returns),
    the paths that decide whether it gets there: the conditions around it (``ctx``), the
    values those conditions are computed from (``taint`` of the local names), and the
    conditions of every earlier exit that could have skipped it. Each such set is one group.
    ``polarity`` says what a ``return`` is: ``"raise"`` a validator's (success, or for a
    ``before`` validator the data it hands on), ``"truthy"`` / ``"falsy"`` a helper whose
    result fails the check when truthy / falsy, ``"value"`` a property's or helper's value.
    """

    def __init__(self, schema: Schema, fn: ast.FunctionDef, env: dict[str, _Den],
                 taint: dict[str, set[_Path]], polarity: str, globs: dict, depth: int,
                 info: set[str] = frozenset(), hands_on: bool = False) -> None:
        self.schema, self.fn, self.polarity, self.globs = schema, fn, polarity, globs
        self.depth = depth
        self.env = {k: set(v) for k, v in env.items()}
        self.taint = {k: set(v) for k, v in taint.items()}
        self.consts: dict[str, set[str]] = {}
        self.info = set(info)
        self.hands_on = hands_on  # a before validator: the data it returns is validated next
        self.pending: dict[str, tuple] = {}  # name -> a helper call whose result it holds
        self.emitted: list[set[_Path]] = []
        self.value: set[_Path] = set()
        self.whole = False
        self.loops = 0

    # --- results ---------------------------------------------------------------------------

    def run(self) -> None:
        self.block(self.fn.body, set())

    def groups(self) -> list[set[_Path]] | None:
        if self.whole:
            return None
        out: list[set[_Path]] = []
        for g in self.emitted:
            if _EACH in g:
                if g - {_EACH}:  # one field of the data, with other reads: all of it
                    return None
                continue  # a check of each field on its own
            if g and g not in out:
                out.append(g)
        return out

    def flat(self) -> set[_Path] | None:
        """Everything the function's value and failures depend on (None: unknown)."""
        if self.whole:
            return None
        out = set(self.value)
        for g in self.emitted:
            out |= g
        if _EACH in out:
            return None
        return out

    # --- expressions -----------------------------------------------------------------------

    def paths(self, den: _Den, *, roots: bool = True) -> set[_Path]:
        out = set()
        for p, _ in den:
            if p:
                out.add(p)
            elif roots:
                self.whole = True
        return out

    def use(self, node: ast.AST | None) -> set[_Path]:
        """What the value of an expression depends on (all the data it stands for)."""
        den, reads = self.ev(node)
        return reads | self.paths(den)

    def ev(self, node: ast.AST | None) -> tuple[_Den, set[_Path]]:
        if node is None or isinstance(node, (ast.Constant, ast.Lambda)):
            return set(), set()
        if isinstance(node, ast.Name):
            if node.id in self.consts:
                return set(), set()
            return set(self.env.get(node.id, ())), set(self.taint.get(node.id, ()))
        if isinstance(node, ast.Attribute):
            if isinstance(node.value, ast.Name) and node.value.id in self.info \
                    and node.attr == "data":
                return {((), True)}, set()
            den, reads = self.ev(node.value)
            d2, r2 = self.attribute(den, node.attr)
            return d2, reads | r2
        if isinstance(node, ast.Subscript):
            den, reads = self.ev(node.value)
            reads |= self.use(node.slice)
            key = node.slice.value if isinstance(node.slice, ast.Constant) else None
            out = set()
            for p, raw in den:
                if raw and isinstance(key, str):
                    out.add(((*p, key), True))
                else:
                    reads |= self.paths({(p, raw)})
            return out, reads
        if isinstance(node, ast.Call):
            return self.call(node)
        if isinstance(node, ast.IfExp):
            d1, r1 = self.ev(node.body)
            d2, r2 = self.ev(node.orelse)
            return d1 | d2, self.use(node.test) | r1 | r2
        if isinstance(node, ast.BoolOp):
            den, reads = set(), set()
            for v in node.values:
                d, r = self.ev(v)
                den |= d
                reads |= r
            return den, reads
        if isinstance(node, ast.NamedExpr):
            den, reads = self.ev(node.value)
            self.env[node.target.id], self.taint[node.target.id] = set(den), set(reads)
            return den, reads
        if isinstance(node, ast.Dict):
            den, reads = set(), set()
            for k, v in zip(node.keys, node.values, strict=True):
                if k is None:  # {**data, ...}: a copy of the data
                    d, r = self.ev(v)
                    den |= {(p, True) for p, _ in d}
                    reads |= r
                else:
                    reads |= self.use(k) | self.use(v)
            return den, reads
        if isinstance(node, (ast.ListComp, ast.SetComp, ast.GeneratorExp, ast.DictComp)):
            saved = {}
            reads: set[_Path] = set()
            for gen in node.generators:
                it = self.use(gen.iter)
                reads |= it
                for name in _names([gen.target], ast.Store):
                    saved.setdefault(name, (self.env.pop(name, None), self.taint.get(name),
                                            self.consts.pop(name, None)))
                    self.taint[name] = set(it)
                for cond in gen.ifs:
                    reads |= self.use(cond)
            for part in ((node.key, node.value) if isinstance(node, ast.DictComp)
                         else (node.elt,)):
                reads |= self.use(part)
            for name, (e, t, c) in saved.items():
                self._restore(name, e, t, c)
            return set(), reads
        reads = set()
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.expr):
                reads |= self.use(child)
        return set(), reads

    def _restore(self, name: str, e: Any, t: Any, c: Any) -> None:
        for table, v in ((self.env, e), (self.taint, t), (self.consts, c)):
            if v is None:
                table.pop(name, None)
            else:
                table[name] = v

    def attribute(self, den: _Den, attr: str) -> tuple[_Den, set[_Path]]:
        out, reads = set(), set()
        for p, raw in den:
            classes = () if raw else self.schema.classes(p)
            if any(attr in c.model_fields for c in classes):
                out.add(((*p, attr), False))
                continue
            got = self.schema.member_reads(classes, attr)
            if got is None:
                reads |= self.paths({(p, raw)})
            else:
                reads |= {(*p, *r) for r in got}
        return out, reads

    def helper(self, node: ast.Call) -> tuple[Any, dict[str, _Den], dict[str, set]] | None:
        """A call of a dobc function (module level) handed some of the data: the function and
        what its parameters stand for; None otherwise."""
        f = node.func
        if not isinstance(f, ast.Name) or f.id in self.env:
            return None
        func = self.globs.get(f.id)
        mod = getattr(func, "__module__", None) or ""
        if not (inspect.isfunction(func) and (mod.startswith("dobc_cli")
                                              or mod == self.globs.get("__name__"))):
            return None  # a library function: its argument is read whole
        try:
            params = inspect.signature(func).bind(*[None] * len(node.args),
                                                  **{k.arg: None for k in node.keywords
                                                     if k.arg})
        except TypeError:
            return None
        names = list(params.arguments)
        env: dict[str, _Den] = {}
        taint: dict[str, set] = {}
        for name, a in zip(names, [*node.args, *(k.value for k in node.keywords if k.arg)],
                           strict=False):
            if isinstance(a, ast.Starred):
                return None
            d, r = self.ev(a)
            env[name], taint[name] = d, r
        if not any(env.values()):
            return None
        return func, env, taint

    def follow(self, call: tuple, polarity: str) -> _Flow | None:
        func, env, taint = call
        fn = _function_ast(func)
        if fn is None or self.depth >= _MAX_DEPTH:
            return None
        flow = _Flow(self.schema, fn, env, taint, polarity, func.__globals__, self.depth + 1)
        try:
            flow.run()
        except Exception:
            return None
        return flow

    def call(self, node: ast.Call) -> tuple[_Den, set[_Path]]:
        f, args = node.func, node.args
        if isinstance(f, ast.Name) and f.id == "getattr" and len(args) >= 2:
            den, reads = self.ev(args[0])
            names = ({args[1].value} if isinstance(args[1], ast.Constant)
                     and isinstance(args[1].value, str) else
                     self.consts.get(args[1].id) if isinstance(args[1], ast.Name) else None)
            for a in args[2:]:
                reads |= self.use(a)
            if not names:
                return set(), reads | self.paths(den)
            out = set()
            for n in names:
                d, r = self.attribute(den, n)
                out |= d
                reads |= r
            return out, reads
        if isinstance(f, ast.Name) and f.id == "isinstance" and args:
            # The kind of the model's own input (a dict?) is not a cross-field read.
            den, reads = self.ev(args[0])
            return set(), reads | self.paths(den, roots=False) | set().union(
                *(self.use(a) for a in args[1:]))
        if isinstance(f, ast.Name) and f.id == "dict" and len(args) == 1 and not node.keywords:
            den, reads = self.ev(args[0])
            return {(p, True) for p, _ in den}, reads  # a copy of the data
        if isinstance(f, ast.Attribute) and f.attr == "get" and args and \
                isinstance(args[0], ast.Constant) and isinstance(args[0].value, str):
            den, reads = self.ev(f.value)
            for a in args[1:]:
                reads |= self.use(a)
            out = set()
            for p, raw in den:
                if raw:
                    out.add(((*p, args[0].value), True))
                else:
                    reads |= self.paths({(p, raw)})
            return out, reads
        reads: set[_Path] = set()
        h = self.helper(node)
        if h is not None:
            flow = self.follow(h, "value")
            got = flow.flat() if flow is not None else None
            if got is None:
                for d in h[1].values():
                    reads |= self.paths(d)
                for t in h[2].values():
                    reads |= t
            else:
                reads |= got
            return set(), reads
        if isinstance(f, ast.Attribute):
            den, r = self.ev(f.value)
            reads |= r
            raw = {d for d in den if d[1]}
            if raw:  # dict methods (items, keys, ...): the whole dict
                reads |= self.paths(raw)
            d2, r2 = self.attribute(den - raw, f.attr)
            reads |= r2 | self.paths(d2)
        else:
            reads |= self.use(f)
        for a in args:
            reads |= self.use(a.value if isinstance(a, ast.Starred) else a)
        for k in node.keywords:
            reads |= self.use(k.value)
        return set(), reads

    # --- statements ------------------------------------------------------------------------

    def emit(self, group: set[_Path]) -> None:
        self.emitted.append(set(group))

    def block(self, body: list[ast.stmt], ctx: set[_Path]) -> set[_Path] | None:
        """Run a block; the conditions under which it may exit early (None: it cannot)."""
        ctx = set(ctx)
        exits: set[_Path] | None = None
        for st in body:
            e = self.stmt(st, ctx)
            if e is not None:
                exits = (exits or set()) | e
                ctx |= e  # what follows runs only if that exit was not taken
        return exits

    def bind(self, target: ast.AST, value: ast.AST | None, ctx: set[_Path]) -> None:
        if isinstance(target, ast.Name):
            name = target.id
            if isinstance(value, ast.Constant) and isinstance(value.value, str) \
                    and not self.loops:
                self.consts[name] = {value.value}
                self.env.pop(name, None)
                self.taint[name] = set(ctx)
                return
            self.consts.pop(name, None)
            den, reads = self.ev(value)
            if self.loops:  # a value carried round a loop keeps what it came from
                den |= self.env.get(name, set())
                reads |= self.taint.get(name, set())
            self.env[name], self.taint[name] = den, reads | ctx
            if isinstance(value, ast.Call):
                h = self.helper(value)
                if h is not None:
                    self.pending[name] = h
                else:
                    self.pending.pop(name, None)
            return
        if isinstance(target, (ast.Tuple, ast.List)) and isinstance(value, (ast.Tuple, ast.List)) \
                and len(target.elts) == len(value.elts):
            for t, v in zip(target.elts, value.elts, strict=True):
                self.bind(t, v, ctx)
            return
        reads = self.use(value) | ctx
        if isinstance(target, (ast.Subscript, ast.Attribute)):  # x[k] = v: x now holds v
            base = target
            while isinstance(base, (ast.Subscript, ast.Attribute)):
                if isinstance(base, ast.Subscript):
                    reads |= self.use(base.slice)
                base = base.value
            if isinstance(base, ast.Name):
                self.taint[base.id] = self.taint.get(base.id, set()) | reads
            return
        for name in _names([target], ast.Store):
            self.consts.pop(name, None)
            self.pending.pop(name, None)
            self.env[name] = set() if not self.loops else self.env.get(name, set())
            self.taint[name] = reads | (self.taint.get(name, set()) if self.loops else set())

    def bind_loop(self, target: ast.AST, den: _Den, reads: set[_Path]) -> None:
        for name in _names([target], ast.Store):
            self.consts.pop(name, None)
            self.env[name] = set(den)
            self.taint[name] = set(reads) | self.taint.get(name, set())

    def ret(self, value: ast.AST | None, ctx: set[_Path]) -> set[_Path] | None:
        """A return: emit where it fails; the exit condition if it may succeed."""
        pol = self.polarity
        if pol == "raise":
            if self.hands_on and value is not None:
                den, reads = self.ev(value)
                self.emit(ctx | reads | self.paths(den, roots=False))
            return set(ctx)
        if pol == "value":
            self.value |= ctx | self.use(value)
            return set(ctx)
        truth = _truth(value)
        fails = truth is (pol == "truthy") if truth is not None else None
        if fails is True:
            self.emit(ctx)
            return None
        if fails is False:
            return set(ctx)
        self.emit(ctx | self.use(value))
        return set(ctx)

    def stmt(self, st: ast.stmt, ctx: set[_Path]) -> set[_Path] | None:
        if isinstance(st, ast.Assign):
            for t in st.targets:
                self.bind(t, st.value, ctx)
            return None
        if isinstance(st, ast.AnnAssign):
            if st.value is not None:
                self.bind(st.target, st.value, ctx)
            return None
        if isinstance(st, ast.AugAssign):
            for name in _names([st.target], ast.Store):
                self.taint[name] = self.taint.get(name, set()) | self.use(st.value) | ctx
            return None
        if isinstance(st, ast.Expr):
            if isinstance(st.value, ast.Call):
                h = self.helper(st.value)
                if h is not None:  # a helper that raises itself
                    flow = self.follow(h, "raise")
                    if flow is None or flow.groups() is None:
                        self.whole = True
                    else:
                        for g in flow.groups():
                            self.emit(ctx | g)
                    return None
            reads = self.use(st.value) | ctx
            f = st.value.func if isinstance(st.value, ast.Call) else None
            if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name):
                # x.append(v), x.update(...): x may now hold what the call read
                self.taint[f.value.id] = self.taint.get(f.value.id, set()) | reads
            return None
        if isinstance(st, ast.Return):
            return self.ret(st.value, ctx)
        if isinstance(st, ast.Raise):
            self.emit(ctx)
            return None
        if isinstance(st, ast.Assert):
            self.emit(ctx | self.use(st.test))
            return None
        if isinstance(st, (ast.Break, ast.Continue)):
            return set(ctx)
        if isinstance(st, ast.If):
            if self.problem_guard(st, ctx):
                return None
            c = self.use(st.test)
            e1 = self.block(st.body, ctx | c)
            e2 = self.block(st.orelse, ctx | c)
            return None if e1 is None and e2 is None else c | (e1 or set()) | (e2 or set())
        if isinstance(st, ast.For):
            return self.loop(st, ctx)
        if isinstance(st, ast.While):
            c = self.use(st.test)
            self.loops += 1
            e = None
            for _ in range(2):  # twice: what one pass sets, the next reads
                e = self.block(st.body, ctx | c)
            self.loops -= 1
            self.block(st.orelse, ctx | c)
            return None if e is None else c | e
        if isinstance(st, ast.With):
            c = set().union(*(self.use(i.context_expr) for i in st.items))
            return self.block(st.body, ctx | c)
        if isinstance(st, ast.Try):
            e = self.block(st.body, ctx)
            for h in st.handlers:  # reached by any failing statement of the body
                e2 = self.block(h.body, ctx | self.flat_reads(st.body))
                e = e2 if e is None else (e | (e2 or set()))
            for part in (st.orelse, st.finalbody):
                e2 = self.block(part, ctx)
                if e2 is not None:
                    e = (e or set()) | e2
            return e
        if isinstance(st, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Import,
                           ast.ImportFrom, ast.Pass, ast.Global, ast.Nonlocal)):
            return None
        self.whole = True  # match, async, ...: not followed
        return None

    def flat_reads(self, body: list[ast.stmt]) -> set[_Path]:
        """Whatever the statements of a block read (a ``try`` body: any may raise)."""
        out: set[_Path] = set()
        for st in body:
            for child in ast.iter_child_nodes(st):
                if isinstance(child, ast.expr):
                    out |= self.use(child)
        return out

    def problem_guard(self, st: ast.If, ctx: set[_Path]) -> bool:
        """``problem = helper(self); if problem: raise ...`` (or ``if not ok(self): raise``,
        or the call in the test): the helper's own failure groups, not one union."""
        test, negated = st.test, False
        if isinstance(test, ast.UnaryOp) and isinstance(test.op, ast.Not):
            test, negated = test.operand, True
        call = None
        if isinstance(test, ast.Name) and test.id in self.pending:
            call = self.pending[test.id]
        elif isinstance(test, ast.Call):
            call = self.helper(test)
        if call is None or st.orelse or not all(isinstance(b, ast.Raise) for b in st.body):
            return False
        flow = self.follow(call, "falsy" if negated else "truthy")
        groups = flow.groups() if flow is not None else None
        if groups is None:
            return False
        for g in groups:
            self.emit(ctx | g)
        return True

    def loop(self, st: ast.For, ctx: set[_Path]) -> set[_Path] | None:
        it = st.iter
        literal = isinstance(it, (ast.Tuple, ast.List)) and all(
            isinstance(n, ast.Constant) for e in it.elts for n in ast.walk(e)
            if isinstance(n, ast.expr) and not isinstance(n, (ast.Tuple, ast.List)))
        if literal:  # unrolled: one pass per element, the names bound to its constants
            exits: set[_Path] | None = None
            ctx = set(ctx)
            for elt in it.elts:
                self._bind_consts(st.target, elt)
                e = self.block(st.body, ctx)
                if e is not None:
                    exits = (exits or set()) | e
                    ctx |= e
            return exits
        src = it.func.value if (isinstance(it, ast.Call) and isinstance(it.func, ast.Attribute)
                                and it.func.attr in ("items", "keys", "values")
                                and not it.args) else it
        own_items = isinstance(src, ast.Name) and any(
            p == () and raw for p, raw in self.env.get(src.id, ()))
        if own_items:  # each field of the data on its own
            den, reads = set(), {_EACH}
        else:
            den, reads = set(), self.use(it)
        self.loops += 1
        e = None
        for _ in range(2):  # twice: what one pass sets, the next reads
            self.bind_loop(st.target, den, reads | ctx)
            e = self.block(st.body, ctx | reads)
        self.loops -= 1
        self.block(st.orelse, ctx | reads)
        return None if e is None else reads | e

    def _bind_consts(self, target: ast.AST, elt: ast.AST) -> None:
        if isinstance(target, ast.Name):
            if isinstance(elt, ast.Constant) and isinstance(elt.value, str):
                self.consts[target.id] = {elt.value}
                self.env.pop(target.id, None)
            else:
                self.consts.pop(target.id, None)
                self.env[target.id] = set()
            self.taint[target.id] = set()
        elif isinstance(target, (ast.Tuple, ast.List)) and isinstance(elt, (ast.Tuple, ast.List)) \
                and len(target.elts) == len(elt.elts):
            for t, v in zip(target.elts, elt.elts, strict=True):
                self._bind_consts(t, v)
        else:
            for name in _names([target], ast.Store):
                self.consts.pop(name, None)
                self.env[name], self.taint[name] = set(), set()


def _truth(node: ast.AST | None) -> bool | None:
    """The truth of a returned expression when it is plain (a constant, an f-string with
    text), else None."""
    if node is None:
        return False
    if isinstance(node, ast.Constant):
        return bool(node.value)
    if isinstance(node, ast.JoinedStr):
        return any(isinstance(v, ast.Constant) and v.value for v in node.values) or None
    if isinstance(node, (ast.Tuple, ast.List, ast.Dict, ast.Set)):
        return bool(node.elts if not isinstance(node, ast.Dict) else node.keys)
    return None


def _names(nodes: list[ast.AST], ctx: type) -> set[str]:
    return {n.id for root in nodes for n in ast.walk(root)
            if isinstance(n, ast.Name) and isinstance(n.ctx, ctx)}

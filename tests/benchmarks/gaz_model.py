"""Gaz et al.'s own identified Panda model, evaluated from their MATLAB files at run time.

A benchmark reference for issue 14 (bench_identify.py ``--gaz-model DIR``), not a library
feature. Gaz, Cognetti, Oliva, Robuffo Giordano, De Luca, "Dynamic Identification of the
Franka Emika Panda Robot With Retrieval of Feasible Parameters Using Penalty-Based
Optimization" (IEEE RA-L 2019) publish the model they identified, from data that include
the free-motion log bench_identify uses (their README lists it among "the datasets used in
the identification process"), as MATLAB functions (GPL-3; nothing of it is copied into
ismo, the files are read from the user's fetched copy)::

    git clone https://github.com/marcocognetti/FrankaEmikaPandaDynModel
    # the folder matlab/dyn_model_panda

``get_MassMatrix.m`` M(q), ``get_CoriolisVector.m`` c(q, q̇) = C(q, q̇) q̇,
``get_CoriolisMatrix.m`` C(q, q̇), ``get_GravityVector.m`` g(q) and
``get_FrictionTorque.m`` τ_f(q̇); the model is τ = M(q) q̈ + c(q, q̇) + g(q) + τ_f(q̇)
(their ``main.m``). The friction file defines, per joint, the sigmoid

    τ_f,i(q̇_i) = A_i / (1 + exp(−α_i (q̇_i + φ_i))) − A_i / (1 + exp(−α_i φ_i))

with A, α, φ read from its ``fp`` table: zero at q̇_i = 0 (the second term removes the
offset), −A_i/(1 + e^(−α_i φ_i)) for q̇_i → −∞ and A_i − that for q̇_i → +∞ (an
asymmetric Coulomb level, φ_i shifting the switch off q̇ = 0), no viscous term (the
table's second row is not used by the formula). The translator evaluates the file's own
expression; it is not retyped here.

The translator (:func:`parse_function`) reads the subset of MATLAB these files use and
evaluates it vectorised over N samples at once:

* ``function OUT = NAME(ARGS)``; ``%`` comments; ``...`` continuations;
* assignments ``NAME = EXPR;`` (the Symbolic Math Toolbox's ``t2 = cos(q6);`` style);
* ``+ - .* ./ .^`` elementwise, ``* / ^`` where an operand is a scalar (as MATLAB
  defines them there), unary ``-``/``+``, MATLAB's precedence (``-a.^b`` = −(a^b),
  ``a.^-b`` = a^(−b), ``.^`` left-associative);
* ``cos sin tan exp sqrt abs``, ``length``, ``zeros``, ``reshape(X, [r, c])``
  (column-major, as MATLAB);
* matrix literals ``[a, b; c, d]`` (elements separated by commas, rows by ``;`` or a
  line break; whitespace never separates elements), 1-based linear indexing
  ``x(k)`` (column-major), ``x(r, :)``, ``x(:, c)``, ``x(r, c)`` with constant indices;
* ``for i = a:b ... end`` whose body assigns ``y(i) = EXPR`` elementwise (evaluated for
  all i at once).

Every value is an array of shape (rows, columns, S), S = N samples or 1 (a constant);
an argument of the MATLAB function is passed as shape (n, N) and becomes (n, 1, N).
A temporary is dropped after its last use, so the 14 000 temporaries of the Coriolis
vector never live at once. Anything outside the subset raises
:class:`MatlabTranslationError` with the file and line.

Run ``python tests/benchmarks/gaz_model.py DIR`` to print the translation checks
(:func:`translation_checks`) against example-robot-data's hand-less Panda.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import ismo

#: The files of the model in the dyn_model_panda folder, by the term they compute.
FILES = {
    "mass_matrix": "get_MassMatrix.m",
    "coriolis": "get_CoriolisVector.m",
    "coriolis_matrix": "get_CoriolisMatrix.m",
    "gravity": "get_GravityVector.m",
    "friction": "get_FrictionTorque.m",
}


class MatlabTranslationError(ismo.IsmoError, ValueError):
    """A MATLAB file uses something outside the translator's subset (module docstring),
    or is not the Gaz et al. model; the message names the file and line."""


# ------------------------------------------------------------------------ tokens
_TOKEN = re.compile(
    r"""
    (?P<ws>[ \t\r]+)
   |(?P<cont>\.\.\.[^\n]*(?:\n|$))
   |(?P<comment>%[^\n]*)
   |(?P<nl>\n)
   |(?P<num>(?:\d+(?:\.(?![*/^'\\])\d*)?|\.\d+)(?:[eE][+-]?\d+)?)
   |(?P<name>[A-Za-z_]\w*)
   |(?P<op>\.\^|\.\*|\./|[-+*/^(),;=\[\]:])
    """,
    re.VERBOSE,
)


@dataclass(frozen=True)
class _Tok:
    kind: str  # "num", "name", "op", "nl", "eof"
    text: str
    line: int


def _tokens(text: str, source: str) -> list[_Tok]:
    out: list[_Tok] = []
    line, pos = 1, 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:
            raise MatlabTranslationError(
                f"{source}:{line}: {text[pos : pos + 20]!r} is outside the MATLAB subset the "
                "translator reads (tests/benchmarks/gaz_model.py's docstring lists it)."
            )
        kind = m.lastgroup
        assert kind is not None
        if kind in ("num", "name", "op"):
            out.append(_Tok(kind, m.group(), line))
        elif kind == "nl":
            out.append(_Tok("nl", "\n", line))
        line += m.group().count("\n")
        pos = m.end()
    out.append(_Tok("eof", "", line))
    return out


# ------------------------------------------------------------------------ syntax
# Expression nodes (tuples, evaluated by _Evaluator.value):
#   ("num", float) ("name", str) ("call", str, [args]) ("colon",)
#   ("sum", [(sign, node), ...])  ("prod", [(op, node), ...])  (op of the first: "")
#   ("pow", op, base, exponent) ("neg", node) ("matrix", [[node, ...], ...])
Node = tuple[Any, ...]


@dataclass
class _Statement:
    kind: str  # "assign", "for"
    line: int
    target: str = ""
    index: list[Node] = field(default_factory=list)  # y(i) = ... inside a loop
    expr: Node = ("num", 0.0)
    var: str = ""  # for: loop variable, range start and stop, body
    start: Node = ("num", 0.0)
    stop: Node = ("num", 0.0)
    body: list[_Statement] = field(default_factory=list)
    reads: frozenset[str] = frozenset()


_ADD = ("+", "-")
_MUL = (".*", "./", "*", "/")
_POW = (".^", "^")


class _Parser:
    def __init__(self, tokens: list[_Tok], source: str) -> None:
        self.toks = tokens
        self.pos = 0
        self.source = source
        #: Inside parentheses a line break needs '...'; inside [] it separates rows.
        self._in_parens = False

    # -- helpers
    @property
    def tok(self) -> _Tok:
        return self.toks[self.pos]

    def error(self, what: str) -> MatlabTranslationError:
        t = self.tok
        got = "end of file" if t.kind == "eof" else repr(t.text)
        return MatlabTranslationError(
            f"{self.source}:{t.line}: {what}, got {got} (tests/benchmarks/gaz_model.py reads "
            "only the subset its docstring lists)."
        )

    def skip_nl(self) -> None:
        while self.tok.kind == "nl":
            self.pos += 1

    def peek_op(self, *ops: str) -> bool:
        t = self.tok
        if t.kind == "nl" and self._in_parens:
            raise self.error("a line break inside parentheses needs '...'")
        return t.kind == "op" and t.text in ops

    def expect(self, op: str) -> None:
        if not self.peek_op(op):
            raise self.error(f"expected {op!r}")
        self.pos += 1

    def name(self) -> str:
        if self.tok.kind != "name":
            raise self.error("expected a name")
        self.pos += 1
        return self.toks[self.pos - 1].text

    def end_of_statement(self) -> None:
        if self.tok.kind == "eof":
            return
        if self.tok.kind == "nl" or self.peek_op(";", ","):
            self.pos += 1
            return
        raise self.error("expected the end of the statement")

    # -- statements
    def function(self) -> tuple[str, str, list[str], list[_Statement]]:
        self.skip_nl()
        if not (self.tok.kind == "name" and self.tok.text == "function"):
            raise self.error("expected 'function OUT = NAME(ARGS)'")
        self.pos += 1
        bracket = self.peek_op("[")
        if bracket:
            self.pos += 1
        out = self.name()
        if bracket:
            self.expect("]")
        self.expect("=")
        fname = self.name()
        args: list[str] = []
        self.expect("(")
        while not self.peek_op(")"):
            args.append(self.name())
            if not self.peek_op(")"):
                self.expect(",")
        self.pos += 1
        self.end_of_statement()
        body = self.block(top=True)
        return fname, out, args, body

    def block(self, *, top: bool) -> list[_Statement]:
        body: list[_Statement] = []
        while True:
            self.skip_nl()
            t = self.tok
            if t.kind == "eof":
                if not top:
                    raise self.error("expected 'end' closing the for loop")
                return body
            if t.kind == "name" and t.text == "end":
                self.pos += 1
                self.end_of_statement()
                if top:  # the function's own end
                    self.skip_nl()
                    if self.tok.kind != "eof":
                        raise self.error("expected the end of the file after 'end'")
                return body
            if t.kind == "name" and t.text == "function":
                raise self.error("one function per file")
            body.append(self.statement())

    def statement(self) -> _Statement:
        line = self.tok.line
        target = self.name()
        if target == "for":
            var = self.name()
            self.expect("=")
            start = self.expr()
            self.expect(":")
            stop = self.expr()
            self.end_of_statement()
            st = _Statement("for", line, var=var, start=start, stop=stop)
            st.body = self.block(top=False)
            for inner in st.body:
                if inner.kind != "assign" or inner.index != [("name", var)]:
                    raise MatlabTranslationError(
                        f"{self.source}:{inner.line}: a for loop's body may only assign "
                        f"y({var}) = ... elementwise."
                    )
            return st
        index: list[Node] = []
        if self.peek_op("("):
            index = self.args()
        self.expect("=")
        expr = self.expr()
        self.end_of_statement()
        return _Statement("assign", line, target=target, index=index, expr=expr)

    # -- expressions (MATLAB precedence, lowest first)
    def expr(self) -> Node:
        terms = [("+", self.term())]
        while self.peek_op(*_ADD):
            op = self.tok.text
            self.pos += 1
            terms.append((op, self.term()))
        return terms[0][1] if len(terms) == 1 else ("sum", terms)

    def term(self) -> Node:
        factors = [("", self.unary())]
        while self.peek_op(*_MUL):
            op = self.tok.text
            self.pos += 1
            factors.append((op, self.unary()))
        return factors[0][1] if len(factors) == 1 else ("prod", factors)

    def unary(self) -> Node:
        if self.peek_op("-"):
            self.pos += 1
            return ("neg", self.unary())
        if self.peek_op("+"):
            self.pos += 1
            return self.unary()
        return self.power()

    def power(self) -> Node:
        node = self.primary()
        while self.peek_op(*_POW):  # left-associative: a^b^c = (a^b)^c
            op = self.tok.text
            self.pos += 1
            node = ("pow", op, node, self.exponent())
        return node

    def exponent(self) -> Node:
        # MATLAB binds a sign after ^ to the exponent: 2^-1 = 0.5.
        if self.peek_op("-"):
            self.pos += 1
            return ("neg", self.exponent())
        if self.peek_op("+"):
            self.pos += 1
            return self.exponent()
        return self.primary()

    def args(self) -> list[Node]:
        self.expect("(")
        saved, self._in_parens = self._in_parens, True
        out: list[Node] = []
        while not self.peek_op(")"):
            if self.peek_op(":"):
                self.pos += 1
                out.append(("colon",))
            else:
                out.append(self.expr())
            if not self.peek_op(")"):
                self.expect(",")
        self.pos += 1
        self._in_parens = saved
        return out

    def primary(self) -> Node:
        t = self.tok
        if t.kind == "num":
            self.pos += 1
            return ("num", float(t.text))
        if t.kind == "name":
            self.pos += 1
            if self.peek_op("("):
                return ("call", t.text, self.args())
            return ("name", t.text)
        if self.peek_op("("):
            self.pos += 1
            saved, self._in_parens = self._in_parens, True
            node = self.expr()
            self.expect(")")
            self._in_parens = saved
            return node
        if self.peek_op("["):
            return self.matrix()
        raise self.error("expected a number, a name, '(' or '['")

    def matrix(self) -> Node:
        self.expect("[")
        saved, self._in_parens = self._in_parens, False
        rows: list[list[Node]] = [[]]
        while True:
            t = self.tok
            if t.kind == "nl" or self.peek_op(";"):
                self.pos += 1
                if rows[-1]:
                    rows.append([])
                continue
            if self.peek_op("]"):
                self.pos += 1
                break
            if t.kind == "eof":
                raise self.error("expected ']'")
            rows[-1].append(self.expr())
            t = self.tok
            if self.peek_op(","):
                self.pos += 1
            elif not (t.kind == "nl" or self.peek_op(";", "]")):
                raise self.error("matrix elements are separated by ',' and rows by ';'")
        self._in_parens = saved
        if not rows[-1]:
            rows.pop()
        return ("matrix", rows)


def _names(node: Node) -> set[str]:
    """The variables an expression reads (function names excluded by the caller)."""
    out: set[str] = set()
    stack = [node]
    while stack:
        n = stack.pop()
        kind = n[0]
        if kind == "name":
            out.add(n[1])
        elif kind == "call":
            out.add(n[1])
            stack.extend(n[2])
        elif kind in ("sum", "prod"):
            stack.extend(x for _, x in n[1])
        elif kind == "pow":
            stack.extend((n[2], n[3]))
        elif kind == "neg":
            stack.append(n[1])
        elif kind == "matrix":
            stack.extend(x for row in n[1] for x in row)
    return out


def _reads(st: _Statement) -> frozenset[str]:
    if st.kind == "for":
        names = _names(st.start) | _names(st.stop)
        for inner in st.body:
            names |= _reads(inner) | {inner.target}
        return frozenset(names - {st.var})
    names = _names(st.expr)
    for x in st.index:
        names |= _names(x)
    if st.index:
        names.add(st.target)
    return frozenset(names)


# ------------------------------------------------------------------------ values
_ELEMENTWISE: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "cos": np.cos,
    "sin": np.sin,
    "tan": np.tan,
    "exp": np.exp,
    "sqrt": np.sqrt,
    "abs": np.abs,
}


class _Loop:
    """The loop variable of a vectorised ``for i = a:b`` (all of a..b at once)."""

    def __init__(self, start: int, stop: int) -> None:
        self.start, self.stop = start, stop


def _const(x: float) -> np.ndarray:
    return np.full((1, 1, 1), x)


class _Evaluator:
    def __init__(self, env: dict[str, Any], source: str) -> None:
        self.env = env
        self.source = source
        self.line = 0
        self.loop: str | None = None  # the loop variable while in a loop body

    def error(self, what: str) -> MatlabTranslationError:
        return MatlabTranslationError(f"{self.source}:{self.line}: {what}")

    def integer(self, node: Node) -> int:
        v = self.value(node)
        if v.shape != (1, 1, 1) or float(v[0, 0, 0]) != round(float(v[0, 0, 0])):
            raise self.error("an index or size must be a constant integer")
        return int(round(float(v[0, 0, 0])))

    def value(self, node: Node) -> np.ndarray:
        kind = node[0]
        if kind == "num":
            return _const(node[1])
        if kind == "name":
            return self.variable(node[1], bare=True)
        if kind == "sum":
            out: np.ndarray | None = None
            for sign, x in node[1]:
                v = self.value(x)
                if out is None:
                    out = v if sign == "+" else -v
                else:
                    out = out + v if sign == "+" else out - v
            assert out is not None
            return out
        if kind == "prod":
            out = None
            for op, x in node[1]:
                v = self.value(x)
                if out is None:
                    out = v
                    continue
                if op in ("*", "/"):
                    self.scalar_operand(out, v, op)
                out = out * v if op in (".*", "*") else out / v
            assert out is not None
            return out
        if kind == "pow":
            base, exp = self.value(node[2]), self.value(node[3])
            if node[1] == "^" and self.loop is None and not (_scalar(base) and _scalar(exp)):
                raise self.error("a matrix power '^' is outside the subset; use '.^'")
            return np.power(base, exp)
        if kind == "neg":
            return -self.value(node[1])
        if kind == "matrix":
            return self.matrix(node[1])
        if kind == "call":
            return self.call(node[1], node[2])
        raise self.error(f"{kind!r} cannot stand here")

    def scalar_operand(self, a: np.ndarray, b: np.ndarray, op: str) -> None:
        if self.loop is not None:  # inside a vectorised loop body: per-i scalars
            return
        if not (_scalar(a) or _scalar(b)) or (op == "/" and not _scalar(b)):
            raise self.error(
                f"'{op}' on two matrices is a matrix operation, outside the subset; the "
                f"elementwise one is '.{op}'"
            )

    def variable(self, name: str, *, bare: bool) -> np.ndarray:
        if name not in self.env:
            raise self.error(f"{name!r} is used before it is assigned")
        v = self.env[name]
        if isinstance(v, _Loop):
            raise self.error(f"the loop variable {name!r} may only index: x({name})")
        if bare and self.loop is not None and not _scalar(v):
            raise self.error(
                f"{name!r} is a matrix used whole inside the loop over {self.loop!r}; index it"
            )
        return v  # type: ignore[no-any-return]

    def matrix(self, rows: list[list[Node]]) -> np.ndarray:
        if not rows:
            return np.zeros((0, 0, 1))
        values = [[self.value(x) for x in row] for row in rows]
        s = max(v.shape[2] for row in values for v in row)
        blocks = []
        for row in values:
            parts = [np.broadcast_to(v, v.shape[:2] + (s,)) for v in row]
            if len({p.shape[0] for p in parts}) != 1:
                raise self.error("the elements of a matrix row have different heights")
            blocks.append(np.concatenate(parts, axis=1))
        if len({b.shape[1] for b in blocks}) != 1:
            raise self.error("the rows of a matrix literal have different widths")
        return np.concatenate(blocks, axis=0)

    def call(self, name: str, args: list[Node]) -> np.ndarray:
        if name in self.env:
            return self.index(name, args)
        if name in _ELEMENTWISE:
            if len(args) != 1:
                raise self.error(f"{name}() takes one argument")
            return _ELEMENTWISE[name](self.value(args[0]))
        if name == "length":
            v = self.value(args[0])
            return _const(float(max(v.shape[:2]) if v.size else 0))
        if name == "zeros":
            dims = [self.integer(a) for a in args]
            if len(dims) == 1:
                dims *= 2
            if len(dims) != 2:
                raise self.error("zeros() takes one or two sizes")
            return np.zeros((dims[0], dims[1], 1))
        if name == "reshape":
            if len(args) != 2 or args[1][0] != "matrix":
                raise self.error("reshape(X, [rows, cols]) is the form the subset reads")
            x = self.value(args[0])
            dims = [self.integer(d) for row in args[1][1] for d in row]
            if len(dims) != 2 or dims[0] * dims[1] != x.shape[0] * x.shape[1]:
                raise self.error(f"reshape to {dims} does not fit {x.shape[:2]} elements")
            return _reshape(x, dims[0], dims[1])
        raise self.error(f"{name}() is neither a variable nor a function of the subset")

    def index(self, name: str, args: list[Node]) -> np.ndarray:
        x = self.variable(name, bare=False)
        r, c = x.shape[:2]
        if len(args) == 1 and args[0][0] == "name" and isinstance(self.env.get(args[0][1]), _Loop):
            loop = self.env[args[0][1]]
            flat = _reshape(x, r * c, 1)
            if loop.start < 1 or loop.stop > r * c:
                raise self.error(f"{name}({loop.start}:{loop.stop}) exceeds its {r * c} elements")
            return flat[loop.start - 1 : loop.stop]
        if len(args) == 1:
            k = self.integer(args[0])
            if not 1 <= k <= r * c:
                raise self.error(f"{name}({k}) is outside its {r}x{c} elements")
            i, j = (k - 1) % r, (k - 1) // r  # column-major
            return x[i : i + 1, j : j + 1]
        if len(args) == 2:
            sel = []
            for a, n in zip(args, (r, c), strict=True):
                if a[0] == "colon":
                    sel.append(slice(0, n))
                else:
                    k = self.integer(a)
                    if not 1 <= k <= n:
                        raise self.error(f"{name}(...) index {k} is outside 1..{n}")
                    sel.append(slice(k - 1, k))
            return x[sel[0], sel[1]]
        raise self.error(f"{name}(...) with {len(args)} indices is outside the subset")

    def run(self, statements: list[_Statement], keep: set[str]) -> None:
        last: dict[str, int] = {}
        for k, st in enumerate(statements):
            for n in st.reads:
                last[n] = k
        for k, st in enumerate(statements):
            self.line = st.line
            if st.kind == "for":
                self.run_loop(st)
            elif st.index:
                raise self.error(f"{st.target}(...) = ... outside a for loop is outside the subset")
            else:
                self.env[st.target] = self.value(st.expr)
            # Drop every temporary at its last use (or at once if never read).
            for n in st.reads | {st.target}:
                if n not in keep and last.get(n, -1) <= k and n in self.env:
                    del self.env[n]

    def run_loop(self, st: _Statement) -> None:
        start, stop = self.integer(st.start), self.integer(st.stop)
        self.env[st.var] = _Loop(start, stop)
        self.loop = st.var
        try:
            for inner in st.body:
                self.line = inner.line
                target = self.variable(inner.target, bare=False)
                r, c = target.shape[:2]
                if min(r, c) != 1 or not (1 <= start and stop <= r * c):
                    raise self.error(f"{inner.target}({st.var}) needs a vector of {stop} elements")
                v = self.value(inner.expr)
                n = stop - start + 1
                if v.shape[:2] not in ((n, 1), (1, 1)):
                    raise self.error(f"{inner.target}({st.var}) = ... is not elementwise in i")
                s = max(v.shape[2], target.shape[2])
                flat = np.array(np.broadcast_to(_reshape(target, r * c, 1), (r * c, 1, s)))
                flat[start - 1 : stop] = v
                self.env[inner.target] = _reshape(flat, r, c)
        finally:
            del self.env[st.var]
            self.loop = None


def _scalar(v: np.ndarray) -> bool:
    return v.shape[0] == 1 and v.shape[1] == 1


def _reshape(x: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """MATLAB's reshape of the first two axes: column-major on both sides."""
    s = x.shape[2]
    flat = x.transpose(1, 0, 2).reshape(-1, s)  # element k = x[k % r, k // r]
    return flat.reshape(cols, rows, s).transpose(1, 0, 2)


# ------------------------------------------------------------------------ functions
@dataclass(frozen=True)
class MatlabFunction:
    """One translated MATLAB function, evaluated over N samples at once.

    Attributes:
        name: the function's name.
        output: the name of its output variable.
        arguments: the names of its arguments.
        source: the file (or label) it was read from.
    """

    name: str
    output: str
    arguments: tuple[str, ...]
    source: str
    statements: tuple[_Statement, ...] = field(repr=False)

    def __call__(self, *args: Any) -> np.ndarray:
        """Evaluate on ``args``, each of shape (n,) (one sample) or (n, N) (N samples).

        Returns:
            The output as shape (rows, cols, N) (N = 1 if every argument is a
            single sample).
        """
        if len(args) != len(self.arguments):
            raise MatlabTranslationError(
                f"{self.source}: {self.name} takes {len(self.arguments)} arguments "
                f"({', '.join(self.arguments)}), got {len(args)}."
            )
        env: dict[str, Any] = {}
        samples = 1
        for name, a in zip(self.arguments, args, strict=True):
            x = np.asarray(a, dtype=np.float64)
            if x.ndim == 1:
                x = x[:, None]
            if x.ndim != 2:
                raise MatlabTranslationError(
                    f"{self.source}: argument {name} must have shape (n,) or (n, N), got {x.shape}."
                )
            samples = max(samples, x.shape[1])
            env[name] = x[:, None, :]
        ev = _Evaluator(env, self.source)
        ev.run(list(self.statements), keep={self.output, *self.arguments})
        if self.output not in env:
            raise MatlabTranslationError(f"{self.source}: {self.output} is never assigned.")
        out = env[self.output]
        return np.array(np.broadcast_to(out, out.shape[:2] + (samples,)))


def parse_function(text: str, source: str = "<string>") -> MatlabFunction:
    """Translate the text of a MATLAB function file (module docstring's subset)."""
    parser = _Parser(_tokens(text, source), source)
    name, output, args, body = parser.function()
    for st in body:
        st.reads = _reads(st)
    return MatlabFunction(name, output, tuple(args), source, tuple(body))


def load_function(path: Path | str) -> MatlabFunction:
    """:func:`parse_function` of a file."""
    path = Path(path)
    return parse_function(path.read_text(encoding="utf-8"), str(path))


# ------------------------------------------------------------------------ the model
class GazModel:
    """τ = M(q) q̈ + c(q, q̇) + g(q) + τ_f(q̇) of Gaz et al., from their dyn_model_panda folder.

    Arrays follow ismo's layout: q, q̇, q̈ of shape (N, 7) [rad, rad/s, rad/s²]; the
    files are translated on first use.
    """

    def __init__(self, folder: Path | str) -> None:
        self.folder = Path(folder)
        missing = [f for f in FILES.values() if not (self.folder / f).is_file()]
        if missing:
            raise MatlabTranslationError(
                f"{self.folder} lacks {', '.join(missing)}: pass the matlab/dyn_model_panda "
                "folder of https://github.com/marcocognetti/FrankaEmikaPandaDynModel."
            )
        self._functions: dict[str, MatlabFunction] = {}

    def function(self, term: str) -> MatlabFunction:
        """The translated function of ``term`` (a key of :data:`FILES`)."""
        if term not in self._functions:
            self._functions[term] = load_function(self.folder / FILES[term])
        return self._functions[term]

    @staticmethod
    def _samples(x: Any) -> np.ndarray:
        a = np.atleast_2d(np.asarray(x, dtype=np.float64))
        if a.shape[1] != 7:
            raise MatlabTranslationError(f"the Gaz model is for 7 joints; got shape {a.shape}.")
        return a.T

    def mass_matrix(self, q: Any) -> np.ndarray:
        """M(q) [kg m²], shape (N, 7, 7)."""
        return self.function("mass_matrix")(self._samples(q)).transpose(2, 0, 1)

    def coriolis(self, q: Any, v: Any) -> np.ndarray:
        """c(q, q̇) = C(q, q̇) q̇ [N m], shape (N, 7)."""
        return self.function("coriolis")(self._samples(q), self._samples(v))[:, 0].T

    def coriolis_matrix(self, q: Any, v: Any) -> np.ndarray:
        """C(q, q̇) [N m s/rad], shape (N, 7, 7)."""
        f = self.function("coriolis_matrix")
        return f(self._samples(q), self._samples(v)).transpose(2, 0, 1)

    def gravity(self, q: Any) -> np.ndarray:
        """g(q) [N m], shape (N, 7)."""
        return self.function("gravity")(self._samples(q))[:, 0].T

    def friction(self, v: Any) -> np.ndarray:
        """τ_f(q̇) [N m], shape (N, 7) (the sigmoid of the module docstring)."""
        return self.function("friction")(self._samples(v))[:, 0].T

    def rigid_body_torque(self, q: Any, v: Any, a: Any) -> np.ndarray:
        """M(q) q̈ + c(q, q̇) + g(q) [N m], shape (N, 7)."""
        acc = np.atleast_2d(np.asarray(a, dtype=np.float64))
        m = self.mass_matrix(q)
        return np.einsum("nij,nj->ni", m, acc) + self.coriolis(q, v) + self.gravity(q)

    def torque(self, q: Any, v: Any, a: Any) -> np.ndarray:
        """τ = M(q) q̈ + c(q, q̇) + g(q) + τ_f(q̇) [N m], shape (N, 7) (their main.m)."""
        return self.rigid_body_torque(q, v, a) + self.friction(v)


# ------------------------------------------------------------------------ checks
@dataclass(frozen=True)
class TranslationChecks:
    """How the translated model compares with itself and with a Pinocchio model.

    Attributes:
        gravity_vs_robot: max |g_Gaz − g_robot| over the configurations [N m].
        gravity_scale: max |g_robot| over the configurations [N m].
        mass_vs_robot: max |M_Gaz − M_robot| over the configurations [kg m²].
        mass_scale: max |M_robot| over the configurations [kg m²].
        coriolis_vs_robot: max |c_Gaz − c_robot| over the configurations [N m].
        coriolis_scale: max |c_robot| over the configurations [N m].
        mass_asymmetry: max |M − Mᵀ| of the Gaz model [kg m²].
        mass_min_eigenvalue: smallest eigenvalue of the Gaz M(q) [kg m²].
        matrix_vs_vector: max |C(q, q̇) q̇ − c(q, q̇)| of the two Gaz files [N m] (a
            row-major reading of the reshape would give Cᵀ q̇ instead).
        christoffel: max |c(q, q̇) − (Ṁ q̇ − ½ ∂(q̇ᵀ M q̇)/∂q)| with the derivatives of
            the Gaz M(q) by central differences [N m]: c and M from the two files agree.
        friction_at_rest: max |τ_f(0)| [N m].
    """

    gravity_vs_robot: float
    gravity_scale: float
    mass_vs_robot: float
    mass_scale: float
    coriolis_vs_robot: float
    coriolis_scale: float
    mass_asymmetry: float
    mass_min_eigenvalue: float
    matrix_vs_vector: float
    christoffel: float
    friction_at_rest: float


def translation_checks(
    model: GazModel, robot: ismo.Robot, *, samples: int = 8, seed: int = 0
) -> TranslationChecks:
    """Compare the Gaz model with ``robot`` (the hand-less Panda) at seeded random states."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.position_limits
    q = rng.uniform(lo, hi, size=(samples, 7))
    v = rng.uniform(-1.0, 1.0, size=(samples, 7))
    g = model.gravity(q)
    m = model.mass_matrix(q)
    c = model.coriolis(q, v)
    g_r = np.array([robot.gravity(x) for x in q])
    m_r = np.array([robot.mass_matrix(x) for x in q])
    c_r = (
        np.array([robot.inverse_dynamics(x, y, np.zeros(7)) for x, y in zip(q, v, strict=True)])
        - g_r
    )
    cm = model.coriolis_matrix(q, v)
    # c_i = Σ_jk (∂M_ij/∂q_k − ½ ∂M_jk/∂q_i) q̇_j q̇_k by central differences of M.
    h = 1e-5
    dm_v = (model.mass_matrix(q + h * v) - model.mass_matrix(q - h * v)) / (2 * h)
    quad = np.empty((samples, 7))
    for i in range(7):
        e = np.zeros(7)
        e[i] = h
        dmi = (model.mass_matrix(q + e) - model.mass_matrix(q - e)) / (2 * h)
        quad[:, i] = np.einsum("nj,njk,nk->n", v, dmi, v)
    c_fd = np.einsum("nij,nj->ni", dm_v, v) - 0.5 * quad
    return TranslationChecks(
        gravity_vs_robot=float(np.abs(g - g_r).max()),
        gravity_scale=float(np.abs(g_r).max()),
        mass_vs_robot=float(np.abs(m - m_r).max()),
        mass_scale=float(np.abs(m_r).max()),
        coriolis_vs_robot=float(np.abs(c - c_r).max()),
        coriolis_scale=float(np.abs(c_r).max()),
        mass_asymmetry=float(np.abs(m - m.transpose(0, 2, 1)).max()),
        mass_min_eigenvalue=float(np.linalg.eigvalsh(0.5 * (m + m.transpose(0, 2, 1))).min()),
        matrix_vs_vector=float(np.abs(np.einsum("nij,nj->ni", cm, v) - c).max()),
        christoffel=float(np.abs(c - c_fd).max()),
        friction_at_rest=float(np.abs(model.friction(np.zeros((1, 7)))).max()),
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Print :func:`translation_checks` for a dyn_model_panda folder."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="matlab/dyn_model_panda of the Gaz repository")
    args = parser.parse_args(argv)
    robot = ismo.Robot.from_example_robot_data("panda").without_subtree("panda_hand")
    checks = translation_checks(GazModel(args.folder), robot)
    for name, value in vars(checks).items():
        print(f"{name}: {value:.4g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

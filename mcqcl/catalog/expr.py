"""The expression language of study files: parse a user's expression, check it, and emit
OpenCL C from the parse tree (or evaluate it on the host with NumPy).

A study is input from a stranger, so its expressions are not C: they have a grammar of
their own (``docs/expressions.md``) and the kernel source only ever holds what
:func:`compile_expr` generates from the tree. No pointer, cast, brace, semicolon, statement,
comment or preprocessor text can get through; every number is a double, ``x[k]`` is
checked against the point's dimension, and size, node count and nesting are capped.
Errors quote the expression with a caret under the fault and name the YAML key, at
validation, before anything is compiled or written.

Where an expression is used (the scopes below): integrand ``expr`` and its ``exact``
(mcqcl.catalog.registry), estimator ``g``, ``map`` and ``density`` (mcqcl.catalog.estimators).
"""
from __future__ import annotations

import functools
import math
import numbers
import re
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from ..errors import McqclValueError

MAX_CHARS = 10_000
"""Longest expression text accepted."""
MAX_NODES = 2_000
"""Most parse-tree nodes in one expression (50,000 ``x[0]`` terms crash the compiler)."""
MAX_DEPTH = 100
"""Deepest nesting: parentheses, calls and operator chains (the tree's depth)."""
MAX_REDUCTION_NESTING = 3
"""Most reductions (sum, prod) nested inside one another."""
MAX_REDUCTION_STEPS = 1 << 18
"""Most body evaluations of nested reductions per point: d^k for k nested sum/prod (the
cost of one sample, and of an ``exact`` evaluated on the host)."""


class ExpressionError(McqclValueError):
    """An expression that does not parse or does not fit its scope; the message quotes it
    with a caret at the fault and names its key."""


# ---- the language: constants and functions -----------------------------------------------
@dataclass(frozen=True)
class Function:
    name: str
    arity: int
    c: str            # the OpenCL builtin it becomes
    host: object      # a NumPy-style callable for the host evaluator
    description: str


def _c_round(a):  # OpenCL round: halfway cases away from zero (numpy rounds to even)
    r = np.trunc(a + np.copysign(0.5, a))
    # a + 0.5 rounds up for the largest double below 0.5 and for odd integers >= 2^52
    return np.where(np.abs(a - np.trunc(a)) < 0.5, np.trunc(a), r) * 1.0


def _special(name):
    def f(*a):
        import scipy.special

        return getattr(scipy.special, name)(*a)
    return f


def _sign(a):
    return np.where(np.isnan(a), 0.0, np.sign(a))


FUNCTIONS: Mapping[str, Function] = {f.name: f for f in [
    Function("sqrt", 1, "sqrt", np.sqrt, "square root"),
    Function("cbrt", 1, "cbrt", np.cbrt, "cube root"),
    Function("rsqrt", 1, "rsqrt", lambda a: 1.0 / np.sqrt(a), "1 / sqrt(a)"),
    Function("exp", 1, "exp", np.exp, "e^a"),
    Function("exp2", 1, "exp2", np.exp2, "2^a"),
    Function("exp10", 1, "exp10", lambda a: np.power(10.0, a), "10^a"),
    Function("expm1", 1, "expm1", np.expm1, "e^a - 1"),
    Function("log", 1, "log", np.log, "natural logarithm"),
    Function("log2", 1, "log2", np.log2, "base-2 logarithm"),
    Function("log10", 1, "log10", np.log10, "base-10 logarithm"),
    Function("log1p", 1, "log1p", np.log1p, "log(1 + a)"),
    Function("sin", 1, "sin", np.sin, "sine (radians)"),
    Function("cos", 1, "cos", np.cos, "cosine (radians)"),
    Function("tan", 1, "tan", np.tan, "tangent (radians)"),
    Function("asin", 1, "asin", np.arcsin, "arc sine"),
    Function("acos", 1, "acos", np.arccos, "arc cosine"),
    Function("atan", 1, "atan", np.arctan, "arc tangent"),
    Function("sinh", 1, "sinh", np.sinh, "hyperbolic sine"),
    Function("cosh", 1, "cosh", np.cosh, "hyperbolic cosine"),
    Function("tanh", 1, "tanh", np.tanh, "hyperbolic tangent"),
    Function("asinh", 1, "asinh", np.arcsinh, "inverse hyperbolic sine"),
    Function("acosh", 1, "acosh", np.arccosh, "inverse hyperbolic cosine"),
    Function("atanh", 1, "atanh", np.arctanh, "inverse hyperbolic tangent"),
    Function("erf", 1, "erf", _special("erf"), "error function"),
    Function("erfc", 1, "erfc", _special("erfc"), "1 - erf(a)"),
    Function("tgamma", 1, "tgamma", _special("gamma"), "the gamma function"),
    Function("lgamma", 1, "lgamma", _special("gammaln"), "log |gamma(a)|"),
    Function("fabs", 1, "fabs", np.abs, "absolute value"),
    Function("abs", 1, "fabs", np.abs, "absolute value (fabs)"),
    Function("floor", 1, "floor", np.floor, "largest integer <= a"),
    Function("ceil", 1, "ceil", np.ceil, "smallest integer >= a"),
    Function("trunc", 1, "trunc", np.trunc, "integer part, toward zero"),
    Function("round", 1, "round", _c_round, "nearest integer, halfway away from zero"),
    Function("rint", 1, "rint", np.rint, "nearest integer, halfway to even"),
    Function("sign", 1, "sign", _sign, "-1, 0 or 1 (0 for NaN)"),
    Function("pow", 2, "mcq_user_pow", np.power, "a^b (also written a ^ b)"),
    Function("powr", 2, "mcq_user_powr", np.power, "a^b for a >= 0"),
    Function("atan2", 2, "atan2", np.arctan2, "angle of the point (b, a)"),
    Function("hypot", 2, "hypot", np.hypot, "sqrt(a^2 + b^2) without overflow"),
    Function("fmod", 2, "fmod", np.fmod, "remainder of a / b, sign of a"),
    Function("copysign", 2, "copysign", np.copysign, "|a| with the sign of b"),
    Function("fdim", 2, "fdim", lambda a, b: np.where(a > b, a - b, 0.0), "max(a - b, 0)"),
    Function("fmin", 2, "fmin", np.fmin, "smaller of a, b (a NaN loses)"),
    Function("fmax", 2, "fmax", np.fmax, "larger of a, b (a NaN loses)"),
    Function("min", 2, "fmin", np.fmin, "fmin"),
    Function("max", 2, "fmax", np.fmax, "fmax"),
    Function("step", 2, "step", lambda e, a: np.where(a < e, 0.0, 1.0), "0 if b < a, else 1"),
    Function("fma", 3, "fma", lambda a, b, c: a * b + c, "a * b + c, rounded once"),
    Function("clamp", 3, "clamp", lambda a, lo, hi: np.fmin(np.fmax(a, lo), hi),
             "a limited to [lo, hi]"),
    Function("mix", 3, "mix", lambda a, b, t: a + (b - a) * t, "a + (b - a) t"),
]}

CONSTANTS: Mapping[str, tuple[str, float]] = {
    "M_PI": ("M_PI", math.pi), "pi": ("M_PI", math.pi),
    "M_E": ("M_E", math.e), "e": ("M_E", math.e),
    "M_PI_2": ("M_PI_2", math.pi / 2), "M_PI_4": ("M_PI_4", math.pi / 4),
    "M_1_PI": ("M_1_PI", 1 / math.pi), "M_2_PI": ("M_2_PI", 2 / math.pi),
    "M_2_SQRTPI": ("M_2_SQRTPI", 2 / math.sqrt(math.pi)),
    "M_SQRT2": ("M_SQRT2", math.sqrt(2)), "M_SQRT1_2": ("M_SQRT1_2", math.sqrt(0.5)),
    "M_LN2": ("M_LN2", math.log(2)), "M_LN10": ("M_LN10", math.log(10)),
    "M_LOG2E": ("M_LOG2E", math.log2(math.e)), "M_LOG10E": ("M_LOG10E", math.log10(math.e)),
}
"""Named constants: the OpenCL macro each becomes and its double value (the same bits)."""

REDUCTIONS = {"sum": ("0.0", "+"), "prod": ("1.0", "*")}
"""sum(j, body) and prod(j, body): body at j = 0 .. d-1, accumulated in that order."""

RESERVED = set(FUNCTIONS) | set(CONSTANTS) | set(REDUCTIONS) | {"d"}


# ---- where an expression lives --------------------------------------------------------------
@dataclass(frozen=True)
class Scope:
    """The names an expression may use: ``arrays`` (name -> length: ``x[k]`` needs
    0 <= k < length), ``scalars`` (plain variables) and ``d`` (its value, or None where
    ``d`` has no meaning). Reductions run over j = 0 .. d-1."""

    arrays: tuple[tuple[str, int], ...] = ()
    scalars: tuple[str, ...] = ()
    d: int | None = None

    def length(self, name: str) -> int | None:
        return dict(self.arrays).get(name)

    def describe(self) -> str:
        parts = [f"{a}[0] .. {a}[{n - 1}]" for a, n in self.arrays]
        parts += list(self.scalars)
        if self.d is not None:
            parts.append("d")
        return ", ".join(parts) or "numbers and constants only"


def point_scope(d: int, name: str = "x") -> Scope:
    """An expression in the point x[0] .. x[d-1] and d."""
    return Scope(arrays=((name, int(d)),), d=int(d))


# ---- parse tree ---------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Node:
    kind: str                 # num const d var idx neg not bin cond call red
    pos: int                  # offset in the text (for carets)
    value: object = None      # number, name, operator, function, or reduction kind
    args: tuple = ()
    depth: int = field(default=1, compare=False)
    boolean: bool = False     # a comparison or logical value (a condition)


def _node(kind, pos, value=None, args=(), boolean=False) -> Node:
    depth = 1 + max((a.depth for a in args), default=0)
    return Node(kind, pos, value, tuple(args), depth, boolean)


_TOKEN = re.compile(r"""
    (?P<ws>[ \t\r\n]+)
  | (?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op>&&|\|\||==|!=|<=|>=|[-+*/^<>!?:()\[\],])
""", re.X)

_BINARY = {  # operator: (precedence, right associative)
    "||": (1, False), "&&": (2, False),
    "==": (3, False), "!=": (3, False),
    "<": (4, False), "<=": (4, False), ">": (4, False), ">=": (4, False),
    "+": (5, False), "-": (5, False),
    "*": (6, False), "/": (6, False),
    "^": (8, True),
}
_UNARY_PREC = 7   # -a^b is -(a^b); 2^-1 is 2^(-1)


def _caret(text: str, pos: int) -> str:
    """The expression on one line (whitespace shown as spaces, cut to ~76 characters
    around the fault) and a caret under position ``pos``."""
    flat = "".join(ch if ch.isprintable() and ch.isascii() else
                   " " if ch in "\t\r\n" else "?" for ch in text)
    lo = max(0, min(pos - 38, len(flat) - 76))
    hi = min(len(flat), lo + 76)
    shown = ("..." if lo else "") + flat[lo:hi] + ("..." if hi < len(flat) else "")
    col = pos - lo + (3 if lo else 0)
    return f"\n    {shown}\n    {' ' * col}^"


class _Parser:
    def __init__(self, text: str, key: str):
        self.text, self.key = text, key
        self.toks: list[tuple[str, str, int]] = []
        self.i = 0
        self.nodes = 0
        self.nest = 0
        self._tokenize()

    def fail(self, pos: int, msg: str):
        raise ExpressionError(f"{self.key}: {msg}{_caret(self.text, pos)}")

    def _tokenize(self):
        t, n, pos = self.text, len(self.text), 0
        while pos < n:
            m = _TOKEN.match(t, pos)
            if m is None:
                ch = t[pos]
                what = {";": "statements", "{": "braces", "}": "braces", "#": "preprocessor "
                        "lines", "&": "pointers", "%": "'%' (use fmod(a, b))", "=": "assignment",
                        "'": "character literals", '"': "strings", "~": "bit operators",
                        "|": "bit operators", ".": "members"}.get(ch)
                shown = repr(ch) if ch.isprintable() and ch.isascii() else f"U+{ord(ch):04X}"
                self.fail(pos, f"character {shown} is not part of the expression language"
                          + (f" (no {what})" if what else "")
                          + "; see docs/expressions.md")
            kind = m.lastgroup
            if kind == "num":
                end = m.end()
                if end < n and (t[end].isalnum() or t[end] in "_."):
                    self.fail(pos, f"{t[pos:end + 1]!r}...: not a number (numbers are "
                              f"decimal doubles such as 2, 0.5, 1e-3; no suffixes, hex or "
                              f"octal)")
            if kind != "ws":
                self.toks.append((kind, m.group(), pos))
            pos = m.end()
        self.toks.append(("end", "", n))

    # -- helpers
    def peek(self):
        return self.toks[self.i]

    def take(self):
        tok = self.toks[self.i]
        self.i += 1
        return tok

    def expect(self, op: str, what: str):
        kind, val, pos = self.peek()
        if kind != "op" or val != op:
            self.fail(pos, f"expected {what}, found {self._shown()}")
        return self.take()

    def _shown(self) -> str:
        kind, val, _ = self.peek()
        return "the end of the expression" if kind == "end" else repr(val)

    def make(self, kind, pos, value=None, args=(), boolean=False) -> Node:
        self.nodes += 1
        if self.nodes > MAX_NODES:
            self.fail(pos, f"the expression is too large (more than {MAX_NODES} terms, "
                      f"operators and calls); use sum(j, ...) or prod(j, ...) over the "
                      f"dimensions")
        node = _node(kind, pos, value, args, boolean)
        if node.depth > MAX_DEPTH:
            self.fail(pos, f"the expression is nested too deeply (more than {MAX_DEPTH} "
                      f"levels); use sum(j, ...) or prod(j, ...) for long chains")
        return node

    # -- grammar
    def parse(self) -> Node:
        node = self.expression()
        kind, val, pos = self.peek()
        if kind != "end":
            self.fail(pos, f"unexpected {self._shown()} after a complete expression")
        return node

    def expression(self) -> Node:
        self.nest += 1
        if self.nest > MAX_DEPTH:
            self.fail(self.peek()[2], f"the expression is nested too deeply (more than "
                      f"{MAX_DEPTH} levels)")
        cond = self.binary(1)
        kind, val, pos = self.peek()
        if kind == "op" and val == "?":
            self.take()
            a = self.expression()
            self.expect(":", "':' of the conditional c ? a : b")
            b = self.expression()
            cond = self.make("cond", pos, "?", (cond, a, b))
        self.nest -= 1
        return cond

    def binary(self, min_prec: int) -> Node:
        left = self.unary()
        while True:
            kind, op, pos = self.peek()
            if kind != "op" or op not in _BINARY or _BINARY[op][0] < min_prec:
                return left
            prec, right_assoc = _BINARY[op]
            self.take()
            self.nest += 1
            if self.nest > MAX_DEPTH:
                self.fail(pos, f"the expression is nested too deeply (more than "
                          f"{MAX_DEPTH} levels)")
            right = self.binary(prec if right_assoc else prec + 1)
            self.nest -= 1
            if prec in (3, 4) and (left.kind == "bin" and left.value in _CMP):
                self.fail(pos, "comparisons do not chain (a < b < c); write "
                          "a < b && b < c")
            left = self.make("bin", pos, op, (left, right), boolean=op in _BOOL_OPS)

    def unary(self) -> Node:
        kind, op, pos = self.peek()
        if kind == "op" and op in ("-", "+", "!"):
            self.take()
            self.nest += 1
            if self.nest > MAX_DEPTH:
                self.fail(pos, f"the expression is nested too deeply (more than "
                          f"{MAX_DEPTH} levels)")
            a = self.binary(_UNARY_PREC)
            self.nest -= 1
            if op == "+":
                return a
            if op == "!":
                return self.make("not", pos, "!", (a,), boolean=True)
            return self.make("neg", pos, "-", (a,))
        return self.primary()

    def primary(self) -> Node:
        kind, val, pos = self.take()
        if kind == "num":
            v = float(val)
            if not math.isfinite(v):
                self.fail(pos, f"{val} is out of the range of a double")
            return self.make("num", pos, v)
        if kind == "op" and val == "(":
            e = self.expression()
            self.expect(")", "')'")
            return e
        if kind == "name":
            nk, nv, npos = self.peek()
            if nk == "op" and nv == "(":
                return self.call(val, pos)
            if nk == "op" and nv == "[":
                self.take()
                idx = self.expression()
                self.expect("]", "']' closing the index")
                return self.make("idx", pos, val, (idx,))
            if val in CONSTANTS:
                return self.make("const", pos, val)
            if val == "d":
                return self.make("d", pos, "d")
            return self.make("var", pos, val)
        self.i -= 1
        if kind == "end":
            self.fail(pos, "the expression ends too early: expected a number, a name or "
                      "'('")
        self.fail(pos, f"syntax error: expected a number, a name or '(', found {val!r}")

    def call(self, name: str, pos: int) -> Node:
        self.take()  # (
        self.nest += 1
        if self.nest > MAX_DEPTH:
            self.fail(pos, f"the expression is nested too deeply (more than {MAX_DEPTH} "
                      f"levels)")
        if name in REDUCTIONS:
            vk, var, vpos = self.take()
            if vk != "name" or var in RESERVED:
                self.fail(vpos, f"{name}(j, body): the first argument is the index "
                          f"variable's name (such as j), not {var or 'nothing'!r}")
            self.expect(",", f"',' after the index variable of {name}(j, body)")
            body = self.expression()
            self.expect(")", f"')' closing {name}(j, body)")
            self.nest -= 1
            return self.make("red", pos, name, (self.make("var", vpos, var), body))
        args = []
        if not (self.peek()[0] == "op" and self.peek()[1] == ")"):
            args.append(self.expression())
            while self.peek()[0] == "op" and self.peek()[1] == ",":
                self.take()
                args.append(self.expression())
        self.expect(")", f"')' or ',' in the call of {name}")
        self.nest -= 1
        if name not in FUNCTIONS:
            self.fail(pos, f"unknown function {name!r}; the functions are "
                      f"{', '.join(sorted(FUNCTIONS))} (and sum, prod over j)")
        f = FUNCTIONS[name]
        if len(args) != f.arity:
            self.fail(pos, f"{name} takes {f.arity} argument{'s' if f.arity > 1 else ''}, "
                      f"got {len(args)}")
        return self.make("call", pos, name, args)


_CMP = ("<", "<=", ">", ">=", "==", "!=")
_BOOL_OPS = _CMP + ("&&", "||")


# ---- checking against a scope -------------------------------------------------------------
class _Checker:
    """Names, types (number or condition) and index ranges against a :class:`Scope`."""

    def __init__(self, parser: _Parser, scope: Scope):
        self.p, self.scope = parser, scope
        self.bound: list[str] = []    # reduction variables in scope, outermost first

    def fail(self, node: Node, msg: str):
        self.p.fail(node.pos, msg)

    def number(self, node: Node, where: str = "here"):
        """node must be a number (not a condition)."""
        if node.boolean:
            self.fail(node, f"a condition (comparison or logic) cannot be used as a number "
                      f"{where}; write (c ? 1 : 0)")
        self.check(node)

    def condition(self, node: Node):
        if not node.boolean:
            self.fail(node, "expected a condition here (a comparison such as x[0] < 0.5, "
                      "or &&, ||, !)")
        self.check(node)

    def check(self, node: Node):
        k = node.kind
        if k in ("num", "const"):
            return
        if k == "d":
            if self.scope.d is None:
                self.fail(node, f"'d' has no meaning here; this expression may use "
                          f"{self.scope.describe()}")
            return
        if k == "var":
            if node.value in self.bound or node.value in self.scope.scalars:
                return
            if self.scope.length(node.value) is not None:
                n = self.scope.length(node.value)
                self.fail(node, f"{node.value} is the point; write {node.value}[0] .. "
                          f"{node.value}[{n - 1}] for its coordinates")
            self.fail(node, f"unknown name {node.value!r}; this expression may use "
                      f"{self.scope.describe()}, the constants {', '.join(CONSTANTS)} and "
                      f"reduction indices (sum(j, ...))")
        if k == "idx":
            n = self.scope.length(node.value)
            if n is None:
                if node.value in FUNCTIONS or node.value in CONSTANTS:
                    self.fail(node, f"{node.value} cannot be indexed")
                self.fail(node, f"unknown array {node.value!r}; this expression may use "
                          f"{self.scope.describe()}")
            lo, hi = self.index_range(node.args[0])
            if lo < 0 or hi >= n:
                shown = str(lo) if lo == hi else f"{lo} .. {hi}"
                at = f" (d = {self.scope.d})" if n == self.scope.d else ""
                self.fail(node, f"index out of range: {node.value}[{shown}], the point has "
                          f"{node.value}[0] .. {node.value}[{n - 1}]{at}")
            return
        if k == "neg":
            return self.number(node.args[0], "after '-'")
        if k == "not":
            return self.condition(node.args[0])
        if k == "bin":
            if node.value in ("&&", "||"):
                for a in node.args:
                    self.condition(a)
            else:
                for a in node.args:
                    self.number(a, f"in '{node.value}'")
            return
        if k == "cond":
            self.condition(node.args[0])
            self.number(node.args[1], "as a branch of ?:")
            self.number(node.args[2], "as a branch of ?:")
            return
        if k == "call":
            for a in node.args:
                self.number(a, f"as an argument of {node.value}")
            return
        if k == "red":
            var = node.args[0].value
            if self.scope.d is None:
                self.fail(node, f"{node.value}(j, ...) runs over j = 0 .. d-1, and 'd' has "
                          f"no meaning here")
            if var in self.bound or var in self.scope.scalars or self.scope.length(var):
                self.fail(node.args[0], f"{var!r} is already a name here; choose another "
                          f"index variable")
            if len(self.bound) >= MAX_REDUCTION_NESTING:
                self.fail(node, f"at most {MAX_REDUCTION_NESTING} sum/prod may be nested")
            steps = self.scope.d ** (len(self.bound) + 1)
            if steps > MAX_REDUCTION_STEPS:
                self.fail(node, f"{len(self.bound) + 1} nested sum/prod at d = "
                          f"{self.scope.d} evaluate their body {steps} times per point, "
                          f"more than {MAX_REDUCTION_STEPS}")
            self.bound.append(var)
            self.number(node.args[1], f"as the body of {node.value}")
            self.bound.pop()
            return
        raise AssertionError(k)

    def index_range(self, node: Node) -> tuple[int, int]:
        """The integer range of an index: integer numbers, d and reduction variables
        under + - * (each variable over 0 .. d-1; interval arithmetic)."""
        k = node.kind
        if k == "num":
            if node.value != int(node.value):
                self.fail(node, f"an index must be an integer, got {node.value!r}")
            v = int(node.value)
            return v, v
        if k == "d" and self.scope.d is not None:
            return self.scope.d, self.scope.d
        if k == "var" and node.value in self.bound:
            return 0, self.scope.d - 1
        if k == "neg":
            lo, hi = self.index_range(node.args[0])
            return -hi, -lo
        if k == "bin" and node.value in ("+", "-", "*"):
            (a, b), (c, e) = (self.index_range(x) for x in node.args)
            if node.value == "+":
                return a + c, b + e
            if node.value == "-":
                return a - e, b - c
            prods = (a * c, a * e, b * c, b * e)
            return min(prods), max(prods)
        self.fail(node, "an index must be an integer built from numbers, d and a "
                  "reduction index with + - * (such as 0, d-1, j)")


def _uses(node: Node, names: set[str]) -> bool:
    if node.kind in ("var", "idx") and node.value in names:
        return True
    return any(_uses(a, names) for a in node.args)


# ---- entry points ---------------------------------------------------------------------------
def check_text(text, key: str) -> str:
    """The expression text, or an :class:`ExpressionError` if it is not a usable string."""
    if not isinstance(text, str):
        raise ExpressionError(f"{key}: expected an expression (a string such as "
                              f"\"x[0] * x[1]\"), got {type(text).__name__}")
    if not text.strip():
        raise ExpressionError(f"{key}: expected a non-empty expression")
    if len(text) > MAX_CHARS:
        raise ExpressionError(f"{key}: the expression has {len(text)} characters, more than "
                              f"the {MAX_CHARS} allowed; use sum(j, ...) or prod(j, ...) over "
                              f"the dimensions")
    return text


@functools.lru_cache(maxsize=512)
def _parse_checked(text: str, key: str, scope: Scope) -> tuple[Node, int]:
    p = _Parser(text, key)
    tree = p.parse()
    _Checker(p, scope).number(tree, "as the expression's value")
    return tree, p.nodes


def parse(text, key: str, scope: Scope) -> Node:
    """The checked parse tree of ``text`` (the value of YAML key ``key``) in ``scope``."""
    return _parse_checked(check_text(text, key), key, scope)[0]


@dataclass(frozen=True)
class CExpr:
    """Generated OpenCL C: ``expr`` (one line, no newline, no semicolon) and the helper
    functions it calls (reductions), to be placed before it (one line each);
    ``smoothness`` the expression's class (:func:`smoothness`)."""

    expr: str
    helpers: str = ""
    smoothness: str = "smooth"


KINKS = {"fabs", "abs", "fmin", "fmax", "min", "max", "clamp", "fdim"}
"""Functions continuous but not differentiable where their arguments meet."""
JUMPS = {"floor", "ceil", "trunc", "round", "rint", "sign", "step", "fmod", "copysign"}
"""Functions with jumps."""


def smoothness(tree: Node, scope: Scope) -> str:
    """The theory class of an expression as a function of its point
    (mcqcl.catalog.registry.SMOOTHNESS): ``discontinuous`` when a ?: condition or a jump function
    (floor, step, ...) depends on the point, ``kink`` for fabs, fmin, ... of the point,
    else ``smooth`` (a singularity such as pow(x, -0.75) is not classified)."""
    point = {a for a, _ in scope.arrays} | set(scope.scalars)
    order = ("smooth", "kink", "discontinuous")

    def walk(node: Node) -> tuple[bool, str]:
        """(whether node depends on the point, its class)"""
        sub = [walk(a) for a in node.args]
        uses = (node.kind in ("var", "idx") and node.value in point) or any(u for u, _ in sub)
        own = "smooth"
        if node.kind == "cond" and sub[0][0]:
            own = "discontinuous"
        elif node.kind == "call" and uses and node.value in JUMPS:
            own = "discontinuous"
        elif node.kind == "call" and uses and node.value in KINKS:
            own = "kink"
        return uses, max([own] + [c for _, c in sub], key=order.index)
    return walk(tree)[1]


def _c_num(v: float) -> str:
    s = repr(float(v))
    return s if any(ch in s for ch in ".e") else s + ".0"


class _Emitter:
    def __init__(self, scope: Scope, prefix: str):
        self.scope, self.prefix = scope, prefix
        self.helpers: list[str] = []
        self.bound: list[str] = []       # user reduction names, outermost first

    def params(self) -> tuple[str, str]:
        """The helper parameters and the matching call arguments in the current scope."""
        decl = [f"const mcq_real *{a}" for a, _ in self.scope.arrays]
        decl += [f"const mcq_real {s}" for s in self.scope.scalars]
        args = [a for a, _ in self.scope.arrays] + list(self.scope.scalars)
        decl += [f"const int mcq_j{i}" for i in range(len(self.bound))]
        args += [f"mcq_j{i}" for i in range(len(self.bound))]
        return ", ".join(decl), ", ".join(args)

    def index(self, node: Node) -> str:
        k = node.kind
        if k == "num":
            return str(int(node.value))
        if k == "d":
            return str(self.scope.d)
        if k == "var":
            return f"mcq_j{self.bound.index(node.value)}"
        if k == "neg":
            return f"(-{self.index(node.args[0])})"
        a, b = (self.index(x) for x in node.args)
        return f"({a} {node.value} {b})"

    def emit(self, node: Node) -> str:
        k = node.kind
        if k == "num":
            return _c_num(node.value) if node.value >= 0 else f"({_c_num(node.value)})"
        if k == "const":
            return CONSTANTS[node.value][0]
        if k == "d":
            return _c_num(self.scope.d)
        if k == "var":
            if node.value in self.bound:
                return f"((double)mcq_j{self.bound.index(node.value)})"
            return node.value
        if k == "idx":
            idx = node.args[0]
            if _uses(idx, set(self.bound)):
                return f"{node.value}[{self.index(idx)}]"
            return f"{node.value}[{Evaluator(self.scope).index(idx)}]"
        if k == "neg":
            a = node.args[0]
            if a.kind == "num":
                return f"({_c_num(-a.value)})"
            return f"(-{self.emit(a)})"
        if k == "not":
            return f"(!{self.emit(node.args[0])})"
        if k == "bin":
            a, b = (self.emit(x) for x in node.args)
            if node.value == "^":
                return f"mcq_user_pow({a}, {b})"
            return f"({a} {node.value} {b})"
        if k == "cond":
            c, a, b = (self.emit(x) for x in node.args)
            # cast arms: over lanes a vector condition selects between lane vectors
            return f"({c} ? (mcq_real)({a}) : (mcq_real)({b}))"
        if k == "call":
            f = FUNCTIONS[node.value]
            args = [self.emit(x) for x in node.args]
            if f.arity > 1 and not f.c.startswith("mcq_user_"):
                # a constant next to a lane vector: no scalar/vector overload mix
                args = [f"(mcq_real)({a})" for a in args]
            return f"{f.c}({', '.join(args)})"
        if k == "red":
            var, body = node.args
            init, op = REDUCTIONS[node.value]
            decl, call = self.params()
            name = f"{self.prefix}{len(self.helpers)}"
            self.helpers.append("")  # reserve the name: inner helpers come first
            slot = len(self.helpers) - 1
            self.bound.append(var.value)
            j = f"mcq_j{len(self.bound) - 1}"
            text = self.emit(body)
            self.bound.pop()
            self.helpers[slot] = (
                f"MCQ_INLINE mcq_real {name}({decl or 'void'}) {{ mcq_real acc = "
                f"(mcq_real){init}; for (int {j} = 0; {j} < {self.scope.d}; ++{j}) "
                f"acc {op}= {text}; return acc; }}")
            return f"{name}({call})"
        raise AssertionError(k)


def compile_expr(text, key: str, scope: Scope, prefix: str = "mcq_uexpr_") -> CExpr:
    """Parse and check ``text`` (YAML key ``key``) in ``scope`` and generate its OpenCL C.

    Helper names start with ``prefix`` (unique per expression in a program). The C is
    evaluated over lane vectors (mcq_real) or scalars alike."""
    tree = parse(text, key, scope)
    em = _Emitter(scope, prefix)
    c = em.emit(tree)
    # helpers are reserved outer-first; define inner ones (which outer ones call) first
    return CExpr(c, " ".join(reversed(em.helpers)), smoothness(tree, scope))


# ---- host evaluation ---------------------------------------------------------------------
class Evaluator:
    """Evaluates a checked tree with NumPy in double: the same semantics as the generated
    C (reductions accumulate in order j = 0, 1, ...), up to the rounding of the math
    functions. ``values`` maps array names to arrays of shape (length, ...) and scalar
    names to arrays."""

    def __init__(self, scope: Scope, values: Mapping | None = None):
        self.scope = scope
        self.values = dict(values or {})
        self.bound: dict[str, int] = {}

    def index(self, node: Node) -> int:
        k = node.kind
        if k == "num":
            return int(node.value)
        if k == "d":
            return int(self.scope.d)
        if k == "var":
            return self.bound[node.value]
        if k == "neg":
            return -self.index(node.args[0])
        a, b = (self.index(x) for x in node.args)
        return a + b if node.value == "+" else a - b if node.value == "-" else a * b

    def eval(self, node: Node):
        k = node.kind
        if k == "num":
            return np.float64(node.value)
        if k == "const":
            return np.float64(CONSTANTS[node.value][1])
        if k == "d":
            return np.float64(self.scope.d)
        if k == "var":
            if node.value in self.bound:
                return np.float64(self.bound[node.value])
            return np.asarray(self.values[node.value], dtype=np.float64)
        if k == "idx":
            return np.asarray(self.values[node.value][self.index(node.args[0])],
                              dtype=np.float64)
        if k == "neg":
            return -self.eval(node.args[0])
        if k == "not":
            return np.logical_not(self.eval(node.args[0]))
        if k == "cond":
            c, a, b = (self.eval(x) for x in node.args)
            return np.where(c, a, b)
        if k == "bin":
            a, b = (self.eval(x) for x in node.args)
            op = node.value
            if op == "&&":
                return np.logical_and(a, b)
            if op == "||":
                return np.logical_or(a, b)
            return {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide,
                    "^": np.power, "<": np.less, "<=": np.less_equal, ">": np.greater,
                    ">=": np.greater_equal, "==": np.equal, "!=": np.not_equal}[op](a, b)
        if k == "call":
            args = [np.asarray(self.eval(x), dtype=np.float64) for x in node.args]
            return np.asarray(FUNCTIONS[node.value].host(*args), dtype=np.float64)
        if k == "red":
            var, body = node.args
            init, op = REDUCTIONS[node.value]
            acc = np.float64(init)
            for j in range(self.scope.d):
                self.bound[var.value] = j
                v = self.eval(body)
                acc = acc + v if op == "+" else acc * v
            del self.bound[var.value]
            return acc
        raise AssertionError(k)


def evaluate(text, key: str, scope: Scope, values: Mapping | None = None):
    """``text`` evaluated on the host (NumPy, double) at ``values``."""
    tree = parse(text, key, scope)
    with np.errstate(all="ignore"):
        return Evaluator(scope, values).eval(tree)


def exact_value(value, d: int, key: str) -> float:
    """An integrand's ``exact``: a number, an expression in ``d`` evaluated on the host in
    double, or a mapping from d to a number."""
    if isinstance(value, bool):
        raise ExpressionError(f"{key}: expected a number, an expression in d or a mapping "
                              f"from d to a number, got {value!r}")
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, str):
        v = float(evaluate(value, key, Scope(d=int(d))))
        if math.isnan(v):
            raise ExpressionError(f"{key}: {value!r} is NaN at d = {d}")
        return v
    if isinstance(value, Mapping):
        for k, v in value.items():
            if isinstance(k, bool) or not isinstance(k, numbers.Integral) or k < 1:
                raise ExpressionError(f"{key}: a mapping from d to the exact value needs "
                                      f"integer keys d >= 1, got {str(k)[:40]!r}")
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                raise ExpressionError(f"{key}[{k}]: expected a number, got "
                                      f"{type(v).__name__}")
        if d not in value:
            raise ExpressionError(f"{key}: no exact value for d = {d}; the mapping gives "
                                  f"d = {', '.join(str(k) for k in sorted(value)[:20])}")
        return float(value[d])
    raise ExpressionError(f"{key}: expected a number, an expression in d (\"1 / (d + 1)\") "
                          f"or a mapping from d to a number ({{2: 0.25, 3: 0.125}}), got "
                          f"{type(value).__name__}")


def check_exact(value, key: str) -> None:
    """Validate an ``exact`` before d is known (its form, and an expression's syntax)."""
    if isinstance(value, str):
        parse(value, key, Scope(d=1))
    elif isinstance(value, Mapping):
        for k in value:
            exact_value(value, k if isinstance(k, int) and not isinstance(k, bool) else 1,
                        key)
    else:
        exact_value(value, 1, key)

"""A small, safe parser for CSG expressions in scene files (never ``eval``/``exec``).

Grammar (precedence as in Python, lowest first, so scenes read like the Python API)::

    expr    := inter ('|' inter)*                 union
    inter   := diff ('&' diff)*                   intersection
    diff    := unary ('-' unary)*                 difference
    unary   := '~' unary | '-' unary | atom       complement, negative number
    atom    := NUMBER | STRING | NAME | NAME '(' [arg (',' arg)*] ')'
             | '(' expr ')' | '[' [expr (',' expr)*] ']'
    arg     := NAME '=' expr | expr

Names resolve through a callback (to scene objects); calls go only to the functions
in :data:`FUNCTIONS`.  Errors raise :class:`ExprError` with the column.  Nesting
(parentheses, brackets, calls, prefix ``~`` and ``-``) deeper than :data:`MAX_DEPTH`
levels is refused with a clean ExprError, well before Python's recursion limit.
"""
from __future__ import annotations

import inspect
import math
import re

from ..errors import VolcsgError
from .. import shapes
from ..shapes import csg
from ..shapes.base import Shape


# The deepest nesting an expression may have: each level of '(' '[' a call, '~' or a
# prefix '-' costs the parser about five Python frames, so 64 stays far below the
# interpreter's recursion limit (1000) even inside a chain of objects.
MAX_DEPTH = 64
_QUOTED = 80      # the longest expression a message quotes whole; longer ones: this much of it


class ExprError(VolcsgError):
    """A CSG expression is malformed or cannot be evaluated.

    Parameters
    ----------
    message : str
        What is wrong.
    text : str, optional
        The expression.
    pos : int, optional
        0-based offset into ``text``; the message names column ``pos + 1``.
    """

    def __init__(self, message, text=None, pos=None):
        self.message, self.text, self.pos = message, text, pos
        where = ""
        if text is not None and pos is not None:
            where = f" at column {pos + 1} of {text!r}"
            if len(text) > _QUOTED:           # a long expression: the part around the column
                lo = max(0, min(pos - _QUOTED // 2, len(text) - _QUOTED))
                where = (f" at column {pos + 1} of a {len(text)}-character expression, near "
                         f"{text[lo:lo + _QUOTED]!r}")
        super().__init__(message + where)


_TOKEN = re.compile(r"""
    (?P<ws>\s+)
  | (?P<number>(?:\d+\.\d*|\.\d+|\d+)(?:[eE][+-]?\d+)?)
  | (?P<string>"[^"\\]*"|'[^'\\]*')
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op>[|&\-~(),=\[\]])
""", re.VERBOSE)


def tokenize(text):
    """Split an expression into tokens.

    Parameters
    ----------
    text : str
        The expression.

    Returns
    -------
    list of (kind, value, pos)
        ``kind`` is ``"number"``, ``"string"`` (quotes included), ``"name"`` or
        ``"op"`` (one of ``| & - ~ ( ) , = [ ]``); ``pos`` is the 0-based offset in
        ``text``.  White space is dropped and the list ends with
        ``("end", "", len(text))``.

    Raises
    ------
    ExprError
        At the first character that starts no token (a string with a backslash
        included).
    """
    out, pos = [], 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m:
            raise ExprError(f"unexpected character {text[pos]!r}", text, pos)
        kind = m.lastgroup
        if kind != "ws":
            out.append((kind, m.group(), pos))
        pos = m.end()
    out.append(("end", "", len(text)))
    return out


def _translate(shape, offset):
    return _need_shape(shape, "translate").translate(offset)


def _rotate(shape, axis, degrees, about=(0.0, 0.0, 0.0)):
    return _need_shape(shape, "rotate").rotate(axis, degrees, about)


def _scale(shape, factor, about=(0.0, 0.0, 0.0)):
    return _need_shape(shape, "scale").scale(factor, about)


def _need_shape(x, what):
    if not isinstance(x, Shape):
        raise ExprError(f"{what} needs a shape, got {_describe(x)}")
    return x


#: The only functions an expression may call.
FUNCTIONS = {
    "union": csg.union,
    "intersection": csg.intersection,
    "difference": csg.difference,
    "complement": csg.complement,
    "blend_union": csg.blend_union,
    "blend_intersection": csg.blend_intersection,
    "offset": csg.offset,
    "translate": _translate,
    "rotate": _rotate,
    "scale": _scale,
    # the modelling vocabulary (issue 15): profiles, extrude/revolve, shell, repetition, warps
    **{f.__name__: f for f in (shapes.circle, shapes.rectangle, shapes.polygon, shapes.regular_polygon,
                               shapes.extrude, shapes.revolve, shapes.shell, shapes.repeat, shapes.mirror,
                               shapes.polar_array, shapes.twist, shapes.bend, shapes.taper)},
}


def _describe(x):
    if isinstance(x, Shape):
        return "a shape"
    if isinstance(x, str):
        return f"the string {x!r}"
    if isinstance(x, list):
        return "a list"
    return f"the number {x!r}"


class _Parser:
    def __init__(self, text, resolve):
        self.text, self.resolve = text, resolve
        self.toks = tokenize(text)
        self.i = 0
        self.depth = 0

    def enter(self, pos):
        """One level deeper (at offset ``pos``); refused beyond :data:`MAX_DEPTH`."""
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise ExprError(f"nesting deeper than {MAX_DEPTH} levels", self.text, pos)

    def leave(self):
        """One level back up."""
        self.depth -= 1

    def peek(self):
        """The current token, not consumed."""
        return self.toks[self.i]

    def take(self, value=None):
        """Consume the current token, which must have ``value`` when given."""
        tok = self.toks[self.i]
        if value is not None and tok[1] != value:
            found = "the end" if tok[0] == "end" else repr(tok[1])
            raise ExprError(f"expected {value!r}, found {found}", self.text, tok[2])
        self.i += 1
        return tok

    def parse(self):
        """The whole text: ``expr`` followed by the end."""
        if self.peek()[0] == "end":
            raise ExprError("empty expression", self.text, 0)
        v = self.union()
        tok = self.peek()
        if tok[0] != "end":
            raise ExprError(f"unexpected {tok[1]!r}", self.text, tok[2])
        return v

    def _binary(self, sub, op, fn):
        left = sub()
        while self.peek()[1] == op:
            pos = self.take()[2]
            right = sub()
            for side in (left, right):
                if not isinstance(side, Shape):
                    raise ExprError(f"{op!r} needs shapes on both sides, got {_describe(side)}", self.text, pos)
            left = fn(left, right)
        return left

    def union(self):
        """``expr := inter ('|' inter)*``: union."""
        return self._binary(self.inter, "|", lambda a, b: a | b)

    def inter(self):
        """``inter := diff ('&' diff)*``: intersection."""
        return self._binary(self.diff, "&", lambda a, b: a & b)

    def diff(self):
        """``diff := unary ('-' unary)*``: difference."""
        return self._binary(self.unary, "-", lambda a, b: a - b)

    def unary(self):
        """``unary := '~' unary | '-' unary | atom``: complement, negative number."""
        tok = self.peek()
        if tok[1] == "~":
            self.take()
            self.enter(tok[2])
            v = self.unary()
            self.leave()
            if not isinstance(v, Shape):
                raise ExprError(f"'~' needs a shape, got {_describe(v)}", self.text, tok[2])
            return ~v
        if tok[1] == "-":
            self.take()
            self.enter(tok[2])
            v = self.unary()
            self.leave()
            if isinstance(v, Shape) or not isinstance(v, float):
                raise ExprError(f"unary '-' applies to numbers only, got {_describe(v)}", self.text, tok[2])
            return -v
        return self.atom()

    def atom(self):
        """``atom := NUMBER | STRING | NAME | call | '(' expr ')' | list``."""
        kind, value, pos = self.take()
        if kind == "number":
            if not math.isfinite(float(value)):
                raise ExprError(f"the number {value} is too large", self.text, pos)
            return float(value)
        if kind == "string":
            return value[1:-1]
        if value == "(":
            self.enter(pos)
            v = self.union()
            self.take(")")
            self.leave()
            return v
        if value == "[":
            self.enter(pos)
            items = []
            if self.peek()[1] != "]":
                items.append(self.union())
                while self.peek()[1] == ",":
                    self.take()
                    items.append(self.union())
            self.take("]")
            self.leave()
            return items
        if kind == "name":
            if self.peek()[1] == "(":
                return self.call(value, pos)
            return self.resolve(value, self.text, pos)
        found = "end of the expression" if kind == "end" else repr(value)
        raise ExprError(f"unexpected {found}", self.text, pos)

    def call(self, name, pos):
        """``NAME '(' [arg (',' arg)*] ')'``, ``arg := NAME '=' expr | expr``."""
        if name not in FUNCTIONS:
            raise ExprError(f"unknown function {name!r} (known: {', '.join(sorted(FUNCTIONS))})", self.text, pos)
        self.take("(")
        self.enter(pos)
        args, kwargs = [], {}
        if self.peek()[1] != ")":
            while True:
                tok = self.peek()
                if tok[0] == "name" and self.toks[self.i + 1][1] == "=":
                    self.take()
                    self.take("=")
                    if tok[1] in kwargs:
                        raise ExprError(f"{name}() got {tok[1]!r} twice", self.text, tok[2])
                    kwargs[tok[1]] = self.union()
                else:
                    if kwargs:
                        raise ExprError(f"{name}(): positional argument after keyword argument",
                                        self.text, tok[2])
                    args.append(self.union())
                if self.peek()[1] != ",":
                    break
                self.take()
        self.take(")")
        self.leave()
        fn = FUNCTIONS[name]
        try:
            inspect.signature(fn).bind(*args, **kwargs)
        except TypeError as e:
            raise ExprError(f"{name}(): {e}", self.text, pos) from None
        try:
            return fn(*args, **kwargs)
        except ExprError as e:
            raise ExprError(e.message, self.text, pos) from None
        except VolcsgError as e:
            raise ExprError(f"{name}(): {e}", self.text, pos) from None


def parse(text, resolve):
    """Evaluate the CSG expression ``text``.

    Parameters
    ----------
    text : str
        The expression (grammar in the module docstring).
    resolve : callable
        ``resolve(name, text, pos)`` returns the value of a name (or raises
        ExprError).

    Returns
    -------
    Shape, float, str or list
        The value: numbers are floats, ``[...]`` a list, ``a | b``, ``a & b``, ``a - b``
        and ``~a`` Shapes.

    Raises
    ------
    ExprError
        If ``text`` is not a string or is empty, on a syntax error, nesting deeper than
        :data:`MAX_DEPTH` levels, an operator applied
        to something other than shapes (``-`` prefix: other than a number), an unknown
        function, arguments that do not fit the function's signature, or a VolcsgError
        raised by the function (re-raised as an ExprError with the column of the call).
        Errors raised by ``resolve`` propagate unchanged.
    """
    if not isinstance(text, str):
        raise ExprError(f"an expression must be a string, got {type(text).__name__}")
    return _Parser(text, resolve).parse()


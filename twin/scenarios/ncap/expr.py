"""OpenSCENARIO parameter values: ``$name`` references and ``${…}`` expressions, without ``eval``.

An expression is arithmetic on numbers and parameters: ``+ - * / %``, parentheses, unary minus, ``$name``
references, decimal numbers and the constant ``pi`` (the NCAP files use it: ``${$trajectoryOrientation*pi/2}``).
It is tokenised and parsed by recursive descent here; anything else (a function call, ``**``, a name without
``$``) is an error that quotes the expression.
"""
from __future__ import annotations

import math
import re
from typing import Callable, Mapping

TOKEN = re.compile(r"\s*(?:(?P<num>\d+\.\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?|\d+(?:[eE][-+]?\d+)?)"
                   r"|(?P<ref>\$[A-Za-z_][A-Za-z0-9_]*)|(?P<name>[A-Za-z_][A-Za-z0-9_]*)|(?P<op>[-+*/%()]))")
CONSTANTS = {"pi": math.pi}
"""Named constants an expression may use."""


class ExpressionError(ValueError):
    """A malformed expression, an unknown reference or a division by zero."""


def _tokens(text: str) -> list[tuple[str, str]]:
    out, pos = [], 0
    text = text.rstrip()
    while pos < len(text):
        m = TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            raise ExpressionError(f"expression {text!r}: unexpected {text[pos:].strip()[:10]!r}")
        kind = m.lastgroup
        out.append((kind, m.group(kind)))
        pos = m.end()
    return out


def evaluate(text: str, lookup: Callable[[str], float]) -> float:
    """The value of the arithmetic expression ``text`` (the part inside ``${…}``).

    Parameters
    ----------
    text : str
        The expression.
    lookup : callable
        ``lookup(name) -> float`` for a ``$name`` reference (raises KeyError for an unknown one).

    Returns
    -------
    float
    """
    toks = _tokens(text)
    i = 0

    def peek():
        return toks[i] if i < len(toks) else (None, None)

    def take():
        nonlocal i
        tok = peek()
        i += 1
        return tok

    def atom() -> float:
        kind, val = take()
        if kind == "num":
            return float(val)
        if kind == "ref":
            try:
                v = lookup(val[1:])
            except KeyError:
                raise ExpressionError(f"expression {text!r}: unknown parameter {val!r}") from None
            try:
                return float(v)
            except (TypeError, ValueError):
                raise ExpressionError(f"expression {text!r}: parameter {val!r} = {v!r} is not a number") from None
        if kind == "name" and val in CONSTANTS:
            return CONSTANTS[val]
        if (kind, val) == ("op", "("):
            v = additive()
            if take() != ("op", ")"):
                raise ExpressionError(f"expression {text!r}: missing ')'")
            return v
        if (kind, val) == ("op", "-"):
            return -atom()
        if (kind, val) == ("op", "+"):
            return atom()
        raise ExpressionError(f"expression {text!r}: unexpected {val!r}" if val else f"expression {text!r}: ends early")

    def multiplicative() -> float:
        v = atom()
        while peek() in (("op", "*"), ("op", "/"), ("op", "%")):
            op = take()[1]
            w = atom()
            if op == "*":
                v *= w
            elif w == 0.0:
                raise ExpressionError(f"expression {text!r}: division by zero")
            else:
                v = v / w if op == "/" else math.fmod(v, w)
        return v

    def additive() -> float:
        v = multiplicative()
        while peek() in (("op", "+"), ("op", "-")):
            op = take()[1]
            w = multiplicative()
            v = v + w if op == "+" else v - w
        return v

    if not toks:
        raise ExpressionError("empty expression")
    value = additive()
    if i != len(toks):
        raise ExpressionError(f"expression {text!r}: unexpected {toks[i][1]!r}")
    if not math.isfinite(value):
        raise ExpressionError(f"expression {text!r}: not finite ({value})")
    return value


def resolve(raw: str, values: Mapping[str, object]):
    """An attribute's value: ``${expr}`` → float, ``$name`` → that parameter's value, else the text.

    Raises
    ------
    ExpressionError
        For a malformed expression or an unknown parameter.
    """
    s = raw.strip()
    if s.startswith("${") and s.endswith("}"):
        return evaluate(s[2:-1], lambda n: values[n])
    if s.startswith("$"):
        name = s[1:]
        if name not in values:
            raise ExpressionError(f"unknown parameter {s!r}")
        return values[name]
    return raw

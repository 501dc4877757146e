"""Safe expression parsing (strings -> SymPy) and SymPy -> CasADi translation.

User expressions (custom mass matrices) are parsed by walking Python's ``ast``
with a whitelist: names from a given symbol table, numbers, ``+ - * / **``,
unary minus and the functions ``sin cos tan exp log sqrt``. Nothing is passed
to ``eval`` or ``sympify``.
"""
from __future__ import annotations

import ast
from collections.abc import Mapping, Sequence

import casadi as ca
import sympy as sp

ALLOWED_FUNCTIONS = {
    "sin": sp.sin,
    "cos": sp.cos,
    "tan": sp.tan,
    "exp": sp.exp,
    "log": sp.log,
    "sqrt": sp.sqrt,
}

_BINOPS = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a**b,
}


class ExpressionError(ValueError):
    """An expression outside the whitelist; the message says which part."""


def parse_expression(text: str, symbols: Mapping[str, sp.Symbol]) -> sp.Expr:
    """Parse ``text`` into a SymPy expression over ``symbols`` (whitelist only).

    >>> q = sp.Symbol("q")
    >>> parse_expression("1 + 2*cos(q)**2", {"q": q})
    2*cos(q)**2 + 1
    """
    if not isinstance(text, (str, int, float)) or isinstance(text, bool):
        raise ExpressionError(f"expected a string or a number, got {text!r}")
    if isinstance(text, (int, float)):
        return sp.nsimplify(text) if float(text).is_integer() else sp.Float(text)
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"cannot parse {text!r}: {exc.msg}") from None
    return _convert(tree.body, symbols, text)


def _convert(node: ast.AST, symbols: Mapping[str, sp.Symbol], text: str) -> sp.Expr:
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        return _BINOPS[type(node.op)](
            _convert(node.left, symbols, text), _convert(node.right, symbols, text)
        )
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        inner = _convert(node.operand, symbols, text)
        return -inner if isinstance(node.op, ast.USub) else inner
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(
        node.value, bool
    ):
        value = node.value
        return sp.Integer(value) if isinstance(value, int) else sp.Float(value)
    if isinstance(node, ast.Name):
        if node.id in symbols:
            return symbols[node.id]
        if node.id == "pi":
            return sp.pi
        raise ExpressionError(
            f"unknown name {node.id!r} in {text!r} (known: {', '.join(sorted(symbols)) or 'none'}, pi)"
        )
    if isinstance(node, ast.Call):
        name = node.func.id if isinstance(node.func, ast.Name) else ast.dump(node.func)
        if name not in ALLOWED_FUNCTIONS:
            raise ExpressionError(
                f"unknown function {name!r} in {text!r} (allowed: {', '.join(ALLOWED_FUNCTIONS)})"
            )
        if len(node.args) != 1 or node.keywords:
            raise ExpressionError(f"function {name!r} takes exactly one argument in {text!r}")
        return ALLOWED_FUNCTIONS[name](_convert(node.args[0], symbols, text))
    raise ExpressionError(f"construct {type(node).__name__!r} not allowed in {text!r}")


# --------------------------------------------------------------------------
# SymPy -> CasADi
# --------------------------------------------------------------------------
_CA_FUNCS = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.Abs: ca.fabs,
}


def to_casadi(expr: sp.Expr, mapping: Mapping[sp.Symbol, object]):
    """Translate a SymPy expression into a CasADi expression.

    ``mapping`` sends each free symbol to a CasADi SX/MX (or a float). The walk
    is structural (Add, Mul, Pow, the functions of ``ALLOWED_FUNCTIONS``) so no
    generated Python source is executed.
    """
    cache: dict[sp.Basic, object] = {}

    def walk(e: sp.Basic):
        if e in cache:
            return cache[e]
        if e.is_Symbol:
            if e not in mapping:
                raise KeyError(f"symbol {e} has no CasADi counterpart")
            out = mapping[e]
        elif e.is_Number or e in (sp.pi, sp.E):
            out = float(e)
        elif e.is_Add:
            args = [walk(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = out + a
        elif e.is_Mul:
            args = [walk(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = out * a
        elif e.is_Pow:
            base, expo = e.args
            b = walk(base)
            if expo.is_Integer:
                k = int(expo)
                out = _int_power(b, k)
            elif expo == sp.Rational(1, 2):
                out = ca.sqrt(b)
            else:
                out = b ** walk(expo)
        elif e.func in _CA_FUNCS:
            out = _CA_FUNCS[e.func](walk(e.args[0]))
        else:
            raise NotImplementedError(f"no CasADi translation for {e.func}")
        cache[e] = out
        return out

    return walk(sp.sympify(expr))


def _int_power(b, k: int):
    if k == 0:
        return 1.0
    if k < 0:
        return 1.0 / _int_power(b, -k)
    if k == 1:
        return b
    if k == 2:
        return b * b
    return b**k


def matrix_to_casadi(mat: sp.Matrix, mapping: Mapping[sp.Symbol, object]) -> ca.SX:
    """Translate a SymPy matrix entry by entry into a CasADi matrix."""
    rows, cols = mat.shape
    out = ca.SX.zeros(rows, cols) if _is_sx(mapping) else ca.MX.zeros(rows, cols)
    for i in range(rows):
        for j in range(cols):
            if mat[i, j] != 0:
                out[i, j] = to_casadi(mat[i, j], mapping)
    return out


def _is_sx(mapping: Mapping[sp.Symbol, object]) -> bool:
    return not any(isinstance(v, ca.MX) for v in mapping.values())


def symbols_vector(names: Sequence[str], **assumptions) -> list[sp.Symbol]:
    """One SymPy symbol per name, all real unless told otherwise."""
    assumptions.setdefault("real", True)
    return [sp.Symbol(name, **assumptions) for name in names]

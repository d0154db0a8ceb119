"""Pyomo expressions as one deduplicated graph, built in CasADi a level at a time.

Building CasADi SX node by node from Python costs one SWIG call per node (argument
conversion, not arithmetic), and most of a translation's time went there, with ``ca.cse``
on the result after it (benchmarks/README.md). Here the expressions are read in two steps
instead:

1. **A walk in pure Python** (:class:`ExprGraph`) gives every distinct value an integer
   id. A node's id is looked up by its operation and its arguments' ids (hash-consing),
   so equal subexpressions that Pyomo builds as distinct objects (each mode's vector
   field computing ``sin(theta)`` and the friction laws anew) become one node, as
   ``ca.cse`` would make them, at the price of a dictionary lookup. Named Expressions
   are transparent; a sum is a chain of additions and ``x ** n`` is expanded as CasADi
   expands it, so that partial sums and squares are shared as ``ca.cse`` shared them;
   nodes of numbers only are computed in Python, as the node-by-node translation did.
   Each node gets a *level*, one more than its deepest argument.
2. **One CasADi call per (level, operation)** (:meth:`ExprGraph.build`): all the
   products of a level are one elementwise product of two SX vectors gathered from the
   values made so far, and so on. A model of ``N`` intervals repeats one structure
   ``N`` times, so the number of calls depends on the structure (its depth and its kinds
   of operations: about 130 for the robot), not on ``N``; CasADi makes the ``N`` copies
   in C++.

Elementwise SX operations apply to each entry exactly the operation (with CasADi's own
simplifications, ``x * 1 -> x`` and the like) that a scalar one does, so the result is
the node-by-node translation's, with its common subexpressions merged. What is not
merged: two nodes that differ in the graph and that only CasADi's simplifications make
equal, besides the cases above (two ``Expr_if`` on one condition each negate it).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pyomo.core.expr as EXPR
from pyomo.core.expr.numvalue import native_numeric_types

from wmr_ocp.errors import WmrOcpError

_UNARY = {
    "sin": ca.sin,
    "cos": ca.cos,
    "tan": ca.tan,
    "asin": ca.asin,
    "acos": ca.acos,
    "atan": ca.atan,
    "sinh": ca.sinh,
    "cosh": ca.cosh,
    "tanh": ca.tanh,
    "asinh": ca.asinh,
    "acosh": ca.acosh,
    "atanh": ca.atanh,
    "exp": ca.exp,
    "log": ca.log,
    "log10": ca.log10,
    "sqrt": ca.sqrt,
    "abs": ca.fabs,
    "ceil": ca.ceil,
    "floor": ca.floor,
}

# What a Pyomo object is, decided once per Python type (the predicates are type-level).
_BAD, _VAR, _PARAM, _NUMBER, _NAMED = range(5)
_SUM, _MUL, _DIV, _POW, _NEG, _FN, _IF, _INEQ, _EQ, _MAX, _MIN = range(10, 21)
_SQ, _POWC, _LT = range(30, 33)  # and of the graph only: x * x, x ** number, x < y
_NODE_CLASSES = (  # in the order the node-by-node translation tested them
    (EXPR.SumExpression, _SUM),
    (EXPR.ProductExpression, _MUL),
    (EXPR.DivisionExpression, _DIV),
    (EXPR.PowExpression, _POW),
    (EXPR.NegationExpression, _NEG),
    (EXPR.UnaryFunctionExpression, _FN),
    (EXPR.Expr_ifExpression, _IF),
    (EXPR.InequalityExpression, _INEQ),
    (EXPR.EqualityExpression, _EQ),
    (EXPR.MaxExpression, _MAX),
    (EXPR.MinExpression, _MIN),
)
_KINDS: dict[type, int] = {}


def _classify(e) -> int:
    if not hasattr(e, "is_expression_type"):
        return _BAD
    if e.is_variable_type():
        return _VAR
    if e.is_parameter_type():
        return _PARAM
    if not e.is_expression_type():
        return _NUMBER  # NumericConstant and the like
    if e.is_named_expression_type():
        return _NAMED
    for cls, kind in _NODE_CLASSES:
        if isinstance(e, cls):
            return kind
    return -1


def _fold(op: int, arg, v: float) -> float:
    """A negation or function of a number, computed in Python as the node-by-node
    translation did (sums, products and powers of numbers are folded where they are
    met)."""
    if op == _NEG:
        return -v
    return float(getattr(math, arg if arg != "abs" else "fabs")(v))


def _apply(op: int, arg, cols: list[ca.SX]) -> ca.SX:
    """One operation on SX vectors, entry by entry (``cols``: the arguments' vectors)."""
    if op == _SUM:
        out = cols[0]
        for c in cols[1:]:
            out = out + c
        return out
    if op == _MUL:
        return cols[0] * cols[1]
    if op == _DIV:
        return cols[0] / cols[1]
    if op == _SQ:
        return cols[0] * cols[0]
    if op == _POWC:
        return cols[0] ** arg
    if op == _POW:
        return ca.power(cols[0], cols[1])
    if op == _NEG:
        return -cols[0]
    if op == _FN:
        return _UNARY[arg](cols[0])
    if op == _IF:
        return ca.if_else(cols[0], cols[1], cols[2])
    if op == _INEQ:
        return cols[0] <= cols[1]
    if op == _LT:
        return cols[0] < cols[1]
    if op == _EQ:
        return cols[0] == cols[1]
    out = cols[0]
    fn = ca.fmax if op == _MAX else ca.fmin
    for c in cols[1:]:
        out = fn(out, c)
    return out


class ExprGraph:
    """The values of Pyomo expressions as a hash-consed graph of integer ids.

    Call :meth:`add` on each expression (in order: the ids of the variables and
    parameters are given in the order they are first met), then :meth:`build`.

    Attributes
    ----------
    variables : list
        The free Pyomo variables met, in order (the entries of ``x``).
    parameters : list
        The mutable Params and fixed variables met, in order (the entries of ``p``).
    """

    def __init__(self) -> None:
        self.variables: list = []
        self.parameters: list = []
        self._level: list[int] = []  # per id: 0 for a leaf, else 1 + deepest argument
        self._value: list[float | None] = []  # per id: the number, for a constant
        self._leaf: list[tuple[int, int]] = []  # (id, 0 for x / 1 for p) in order met
        self._const: dict = {}  # a number -> its id
        # (level, operation, argument, arity) -> [ids], [ids of their arguments, flat]
        self._groups: dict[tuple, tuple[list[int], list[int]]] = {}
        self.add = self._walker()

    def _walker(self):
        """The function ``add(e) -> id``, a closure over the tables: the walk is the
        translation's main cost (about 2 us a Pyomo node, half of it Pyomo's own
        ``args`` and type tests), so it makes no attribute or method lookups."""
        level, value, const, groups = self._level, self._value, self._const, self._groups
        leaf, variables, parameters = self._leaf, self.variables, self.parameters
        nodes: dict[tuple, int] = {}  # (operation, argument, *argument ids) -> id
        # id(Pyomo object) -> value id, with the object kept alive: ``c.body`` builds a
        # new, temporary expression for some constraints (and Pyomo may make others on
        # the fly), and the id of a freed temporary is reused by the next one, which
        # would hand one expression another's value.
        memo: dict[int, int] = {}
        alive: list = []
        kinds, native = _KINDS, native_numeric_types

        def constant(v: float) -> int:
            key = v if v else (0.0, math.copysign(1.0, v))  # keep -0.0 apart from 0.0
            vid = const.get(key)
            if vid is None:
                vid = const[key] = len(level)
                level.append(0)
                value.append(v)
            return vid

        def symbol(obj, kind: int) -> int:
            vid = len(level)
            level.append(0)
            value.append(None)
            leaf.append((vid, kind))
            (parameters if kind else variables).append(obj)
            return vid

        def node(op: int, arg, a: list[int], lev: int) -> int:
            key = (op, arg, *a)
            vid = nodes.get(key)
            if vid is None:
                vid = nodes[key] = len(level)
                level.append(lev)
                value.append(None)
                group = groups.get((lev, op, arg, len(a)))
                if group is None:
                    group = groups[(lev, op, arg, len(a))] = ([], [])
                group[0].append(vid)
                group[1].extend(a)
            return vid

        def binary(op: int, i: int, j: int) -> int:
            """``x + y``, ``x * y`` or ``x / y`` (most of the nodes: :func:`node` inline)."""
            u, v = value[i], value[j]
            if u is not None and v is not None:
                return constant(u + v if op == _SUM else u * v if op == _MUL else u / v)
            if op == _MUL and i == j:  # x * x: what CasADi makes of it, as of x ** 2
                return node(_SQ, None, [i], level[i] + 1)
            key = (op, None, i, j)
            vid = nodes.get(key)
            if vid is None:
                vid = nodes[key] = len(level)
                li, lj = level[i], level[j]
                lev = (li if li > lj else lj) + 1
                level.append(lev)
                value.append(None)
                group = groups.get((lev, op, None, 2))
                if group is None:
                    group = groups[(lev, op, None, 2)] = ([], [])
                group[0].append(vid)
                group[1].extend(key[2:])
            return vid

        def power(i: int, n: int) -> int:
            """``x ** n`` for an integer ``|n| <= 100``, expanded as CasADi expands it
            (``x ** 3 -> x * sq(x)``), so that its squares are shared with the model's."""
            if n == 0:
                return constant(1.0)
            if n == 1:
                return i
            if n < 0:
                return binary(_DIV, constant(1.0), power(i, -n))
            if n % 2:
                return binary(_MUL, i, power(i, n - 1))
            r = power(i, n // 2)
            return binary(_MUL, r, r)

        def special(op: int, e, a: list[int]) -> int:
            """Powers, functions, negations, comparisons, conditionals, min and max."""
            arg = None
            if op == _POW:
                base, expo = value[a[0]], value[a[1]]
                if expo is not None:
                    if base is not None:
                        return constant(base * base if expo == 2.0 else base**expo)
                    if expo.is_integer() and abs(expo) <= 100:
                        return power(a[0], int(expo))
                    # x ** 0.5 is CasADi's sqrt(x): the same node as the model's sqrt
                    op, arg, a = (_FN, "sqrt", a[:1]) if expo == 0.5 else (_POWC, expo, a[:1])
            elif op == _FN:
                arg = e.getname()
                if arg not in _UNARY:
                    raise WmrOcpError(f"unsupported function {arg!r} in expression {e}")
                if value[a[0]] is not None:
                    return constant(_fold(op, arg, value[a[0]]))
            elif op == _NEG and value[a[0]] is not None:
                return constant(_fold(op, arg, value[a[0]]))
            elif op == _INEQ and e.strict:
                op = _LT
            return node(op, arg, a, 1 + max([level[i] for i in a]))

        get = memo.get

        def add(e) -> int:
            vid = get(id(e))
            if vid is not None:
                return vid
            if type(e) in native:
                return constant(float(e))
            if type(e) is bool:  # a condition Python decided: Expr_if(t <= 1, a, b), t a number
                return constant(float(e))
            kind = kinds.get(type(e))
            if kind is None:
                kind = kinds[type(e)] = _classify(e)
            if kind >= _SUM:
                a = [v if (v := get(id(c))) is not None else add(c) for c in e.args]
                if kind == _SUM:
                    # A chain of additions, as the node-by-node translation made it (so
                    # that two sums with the same first terms share their partial sums).
                    vid = a[0]
                    for j in a[1:]:
                        vid = binary(_SUM, vid, j)
                elif kind == _MUL or kind == _DIV:
                    vid = binary(kind, *a)
                else:
                    vid = special(kind, e, a)
            elif kind == _VAR:
                vid = symbol(e, 1 if e.fixed else 0)
            elif kind == _PARAM:
                # An immutable Param is a number; a mutable one an entry of p.
                vid = constant(float(e())) if e.is_constant() else symbol(e, 1)
            elif kind == _NAMED:
                vid = add(e.expr)
            elif kind == _NUMBER:
                vid = constant(float(e()))
            elif kind == _BAD:
                raise WmrOcpError(f"cannot translate object of type {type(e).__name__}: {e!r}")
            else:
                raise WmrOcpError(f"unsupported expression type {type(e).__name__}: {e}")
            memo[id(e)] = vid
            alive.append(e)
            return vid

        return add

    # -- CasADi --------------------------------------------------------------------------
    def build(self, x: ca.SX, p: ca.SX, ids: list[int]) -> ca.SX:
        """The SX column of the values ``ids``, with ``x`` and ``p`` the symbols of
        :attr:`variables` and :attr:`parameters`."""
        pos = np.empty(len(self._level), dtype=np.int64)  # id -> entry of W below
        leaves = np.array(self._leaf, dtype=np.int64).reshape(-1, 2)
        xs = leaves[leaves[:, 1] == 0, 0]
        ps = leaves[leaves[:, 1] == 1, 0]
        cs = np.fromiter(self._const.values(), dtype=np.int64, count=len(self._const))
        pos[xs] = np.arange(xs.size)
        pos[ps] = xs.size + np.arange(ps.size)
        pos[cs] = xs.size + ps.size + np.arange(cs.size)
        # W: every value, one entry each, filled a level at a time; a level's operations
        # read their arguments from it. (Written in place slice by slice: a vertcat of
        # the whole column per level would copy it every time.)
        W = ca.SX.zeros(len(self._level), 1)
        numbers = ca.DM([self._value[i] for i in cs.tolist()]) if cs.size else ca.DM(0, 1)
        size = 0
        for block in (x, p, numbers):
            if block.numel():
                W[size : size + block.numel()] = block
                size += block.numel()
        by_level: dict[int, list] = {}
        for key, group in self._groups.items():
            by_level.setdefault(key[0], []).append((key, group))
        for lev in sorted(by_level):
            for (_, op, arg, arity), (vids, args) in by_level[lev]:
                cols = pos[np.array(args, dtype=np.int64).reshape(-1, arity)]  # row: a node
                made = _apply(op, arg, [W[cols[:, i].tolist()] for i in range(arity)])
                pos[vids] = size + np.arange(len(vids))
                W[size : size + len(vids)] = made
                size += len(vids)
        return W[pos[np.asarray(ids, dtype=np.int64)].tolist()] if ids else ca.SX(0, 1)

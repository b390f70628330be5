"""Executed floating-point work of a JAX function, with loop trip counts.

XLA's cost analysis (``compiled.cost_analysis()``) counts the body of a while
loop once, whatever its trip count, so for the Newton solves and the
ground-roll integrators of this toolkit it undercounts by the number of
iterations. Here the function's jaxpr is run primitive by primitive on the real
arguments: every ``while`` is iterated in Python until its (concrete) predicate
is false, every ``scan`` step and every taken ``cond`` branch is counted, and
each executed primitive adds its operation count. Under ``vmap`` a while loop
runs until its slowest lane is done, and that is what is counted: the work the
batched program really does.

The operation model follows XLA's HloCostAnalysis in spirit: one flop per output
element of an elementwise op (comparisons and selects included), 2 m n k per
matrix product, one per input element of a reduction, n^3 (2/3) per LU,
n^2 m per triangular solve, and transcendental functions (exp, log, sin, sqrt,
pow, ...) counted separately. Complex arithmetic counts 4x. Data movement
(broadcast, slice, gather, transpose, convert) is free. It counts operations as
written, before XLA's fusion and simplification, so it is an upper bound of
the same kind as XLA's own count.

A scan whose body has no loop inside is counted once per step without being
interpreted (its body is loop-free: the cost per step is fixed); a while body
with loops inside is interpreted per iteration, so nested trip counts are exact.
Interpretation is op-by-op dispatch, slow (seconds for a ground roll), and done
once per benchmark row, outside the timings.
"""

from __future__ import annotations

import math

import jax
import jax.extend as jex
import numpy as np

_ELEMENTWISE = {
    "add",
    "sub",
    "mul",
    "div",
    "neg",
    "max",
    "min",
    "abs",
    "sign",
    "rem",
    "square",
    "add_any",
    "select_n",
    "eq",
    "ne",
    "lt",
    "le",
    "gt",
    "ge",
    "and",
    "or",
    "not",
    "xor",
    "is_finite",
    "clamp",
    "floor",
    "ceil",
    "round",
    "nextafter",
    "integer_pow",
    "real",
    "imag",
    "conj",
    "exp2",
    "copysign",
}
_TRANSCENDENTAL = {
    "exp",
    "log",
    "log1p",
    "expm1",
    "sin",
    "cos",
    "tan",
    "tanh",
    "asin",
    "acos",
    "atan",
    "atan2",
    "sinh",
    "cosh",
    "asinh",
    "acosh",
    "atanh",
    "logistic",
    "pow",
    "sqrt",
    "rsqrt",
    "cbrt",
    "erf",
    "erfc",
    "erf_inv",
    "lgamma",
    "digamma",
}
_REDUCTION = {
    "reduce_sum",
    "reduce_max",
    "reduce_min",
    "reduce_prod",
    "reduce_and",
    "reduce_or",
    "argmax",
    "argmin",
    "cumsum",
    "cumprod",
    "cummax",
    "cummin",
    "cumlogsumexp",
}
_LOOPS = {"while", "scan", "cond"}
#: Call-like primitives: their inner jaxpr is the computation.
_CALLS = {
    "jit",
    "pjit",
    "closed_call",
    "core_call",
    "remat",
    "checkpoint",
    "custom_jvp_call",
    "custom_vjp_call",
    "custom_vjp_call_jaxpr",
}
_COMPILED = {}


def _compiled(closed):
    """A jitted evaluator of a loop-free closed jaxpr (cached: the same jaxpr recurs in loops)."""
    fn = _COMPILED.get(id(closed))
    if fn is None or fn[0] is not closed:
        fn = _COMPILED[id(closed)] = (closed, jax.jit(jex.core.jaxpr_as_fun(closed)))
    return fn[1]


class Counts:
    """Accumulated executed work."""

    def __init__(self):
        self.flops = 0.0
        self.transcendentals = 0.0
        self.while_trips = 0
        self.by_primitive = {}  # executed output elements of each elementwise / transcendental primitive

    def as_dict(self) -> dict:
        return {
            "executed_flops": self.flops,
            "executed_transcendentals": self.transcendentals,
            "while_trips": self.while_trips,
        }


def _size(aval) -> int:
    return int(np.prod(aval.shape)) if aval.shape else 1


def _factor(aval) -> float:
    return 4.0 if np.issubdtype(aval.dtype, np.complexfloating) else 1.0


def _count(eqn, counts: Counts, times: float = 1.0) -> None:
    """Add the work of one primitive (loop-free) ``times`` times."""
    name = eqn.primitive.name
    out = eqn.outvars[0].aval if eqn.outvars else None
    if name in _ELEMENTWISE or name in _TRANSCENDENTAL:
        counts.by_primitive[name] = counts.by_primitive.get(name, 0.0) + times * _size(out) * _factor(out)
    if name in _ELEMENTWISE:
        counts.flops += times * _size(out) * _factor(out)
    elif name in _TRANSCENDENTAL:
        counts.transcendentals += times * _size(out) * _factor(out)
    elif name in _REDUCTION:
        inp = eqn.invars[0].aval
        counts.flops += times * _size(inp) * _factor(inp)
    elif name == "dot_general":
        (lhs_contract, _), _ = eqn.params["dimension_numbers"]
        lhs = eqn.invars[0].aval
        k = math.prod(lhs.shape[d] for d in lhs_contract) if lhs_contract else 1
        counts.flops += times * 2.0 * _size(out) * k * _factor(out)
    elif name == "lu":
        a = eqn.invars[0].aval
        n = a.shape[-1]
        counts.flops += times * (_size(a) // max(n * n, 1)) * (2.0 / 3.0) * n**3 * _factor(a)
    elif name == "triangular_solve":
        a, b = eqn.invars[0].aval, eqn.invars[1].aval
        n = a.shape[-1]
        counts.flops += times * _size(b) * n * _factor(b)
    elif name == "sort":
        inp = eqn.invars[0].aval
        n = inp.shape[eqn.params.get("dimension", -1)] if inp.shape else 1
        counts.flops += times * _size(inp) * max(math.log2(max(n, 2)), 1.0)
    elif name == "custom_linear_solve":  # the primal work is the solve jaxpr's
        _count_static(eqn.params["jaxprs"].solve.jaxpr, counts, times)
    else:
        for sub in _subjaxprs(eqn):  # call-like primitives with a jaxpr inside (jit, custom_jvp, ...)
            _count_static(sub.jaxpr, counts, times)


def _subjaxprs(eqn):
    found = []
    for value in eqn.params.values():
        for v in value if isinstance(value, (tuple, list)) else (value,):
            if isinstance(v, jex.core.ClosedJaxpr):
                found.append(v)
            elif isinstance(v, jex.core.Jaxpr):
                found.append(jex.core.ClosedJaxpr(v, ()))
    return found


def _has_loops(jaxpr) -> bool:
    for eqn in jaxpr.eqns:
        if eqn.primitive.name in _LOOPS or any(_has_loops(s.jaxpr) for s in _subjaxprs(eqn)):
            return True
    return False


def _count_static(jaxpr, counts: Counts, times: float) -> None:
    """Work of a loop-free jaxpr, executed ``times`` times."""
    for eqn in jaxpr.eqns:
        _count(eqn, counts, times)


def _run(closed, args, counts: Counts):
    """Evaluate a closed jaxpr on concrete ``args``, counting the work actually executed."""
    jaxpr = closed.jaxpr
    env = {}

    def read(v):
        return v.val if isinstance(v, jex.core.Literal) else env[v]

    for v, x in zip(jaxpr.constvars, closed.consts):
        env[v] = x
    for v, x in zip(jaxpr.invars, args):
        env[v] = x
    for eqn in jaxpr.eqns:
        invals = [read(v) for v in eqn.invars]
        outs = _eval_eqn(eqn, invals, counts)
        for v, x in zip(eqn.outvars, outs):
            env[v] = x
    return [read(v) for v in jaxpr.outvars]


def _eval_eqn(eqn, invals, counts: Counts):
    name = eqn.primitive.name
    p = eqn.params
    if name == "while":
        nc, nb = p["cond_nconsts"], p["body_nconsts"]
        cconsts, bconsts, carry = invals[:nc], invals[nc : nc + nb], list(invals[nc + nb :])
        nested = _has_loops(p["body_jaxpr"].jaxpr)
        body = None if nested else _compiled(p["body_jaxpr"])
        while True:
            pred = np.asarray(_run(p["cond_jaxpr"], cconsts + carry, counts)[0])
            if not pred.any():
                return carry
            counts.while_trips += 1
            if nested:
                new = _run(p["body_jaxpr"], bconsts + carry, counts)
            else:
                _count_static(p["body_jaxpr"].jaxpr, counts, 1.0)
                new = list(body(*bconsts, *carry))
            if pred.ndim:  # a vmapped loop: it runs while any lane is on, and finished lanes keep their carry
                lanes = [pred.reshape(pred.shape + (1,) * (np.ndim(c) - pred.ndim)) for c in carry]
                selects = sum(int(np.size(c)) for c in carry)  # finished lanes keep their carry
                counts.flops += selects
                counts.by_primitive["select_n"] = counts.by_primitive.get("select_n", 0.0) + selects
                new = [jax.numpy.where(m, n, c) for m, n, c in zip(lanes, new, carry)]
            carry = new
    if name == "scan" and not _has_loops(p["jaxpr"].jaxpr):
        _count_static(p["jaxpr"].jaxpr, counts, float(p["length"]))
        return eqn.primitive.bind(*invals, **p)
    if name == "scan":
        n_consts, n_carry, length = p["num_consts"], p["num_carry"], p["length"]
        consts, carry, xs = (
            invals[:n_consts],
            list(invals[n_consts : n_consts + n_carry]),
            invals[n_consts + n_carry :],
        )
        ys = []
        steps = range(length - 1, -1, -1) if p["reverse"] else range(length)
        for i in steps:
            out = _run(p["jaxpr"], consts + carry + [x[i] for x in xs], counts)
            carry, y = out[:n_carry], out[n_carry:]
            ys.append(y)
        if p["reverse"]:
            ys = ys[::-1]
        stacked = [jax.numpy.stack([y[j] for y in ys]) for j in range(len(eqn.outvars) - n_carry)]
        return carry + stacked
    if name == "cond":
        index = int(np.asarray(invals[0]))
        branches = p["branches"]
        return _run(branches[min(max(index, 0), len(branches) - 1)], invals[1:], counts)
    if name in _CALLS:
        key = next(k for k in ("jaxpr", "call_jaxpr", "fun_jaxpr") if k in p)
        sub = p[key] if isinstance(p[key], jex.core.ClosedJaxpr) else jex.core.ClosedJaxpr(p[key], ())
        if _has_loops(sub.jaxpr):
            return _run(sub, invals, counts)
        _count_static(sub.jaxpr, counts, 1.0)
        return list(_compiled(sub)(*invals))
    if name == "custom_linear_solve" and _has_loops(p["jaxprs"].solve.jaxpr):
        lengths = p["const_lengths"]  # the primal is the solve jaxpr applied to b
        start = lengths.matvec + lengths.vecmat
        return _run(p["jaxprs"].solve, invals[start : start + lengths.solve] + invals[sum(lengths) :], counts)
    _count(eqn, counts)
    out = eqn.primitive.bind(*invals, **p)
    return out if eqn.primitive.multiple_results else [out]


def _executed(fn, args, kwargs) -> Counts:
    flat, tree = jax.tree_util.tree_flatten(args)
    closed = jax.make_jaxpr(lambda *leaves: fn(*jax.tree_util.tree_unflatten(tree, leaves), **kwargs))(*flat)
    counts = Counts()
    _run(closed, flat, counts)
    return counts


def executed_costs(fn, *args, **kwargs) -> dict:
    """{executed_flops, executed_transcendentals, while_trips} of ``fn(*args, **kwargs)`` on these arguments.

    ``kwargs`` are static (closed over). ``fn`` may be jitted; its jaxpr is
    interpreted, not its compiled program.
    """
    return _executed(fn, args, kwargs).as_dict()


def executed_primitives(fn, *args, **kwargs) -> dict:
    """{primitive name: executed output elements} of ``fn(*args, **kwargs)``, for the elementwise and
    transcendental primitives (every loop trip counted, as ``executed_costs``; complex counts 4x)."""
    return dict(_executed(fn, args, kwargs).by_primitive)

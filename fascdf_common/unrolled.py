"""Written-out kernels for the blocks' small linear algebra, whose size is fixed at initialisation.

In CPython a generic dot product (`sum(a * x for a, x in zip(row, state))`) spends most of
its time in the generator and zip machinery: for 4 entries it is about 8 times slower
than the written-out `a0 * x0 + a1 * x1 + a2 * x2 + a3 * x3`. The disturbance-model order
q (1..4) is a parameter, so a block writes out the code for its q once, at
initialisation, compiles it (as the standard library's dataclasses and namedtuple do),
and binds its constant matrices in a closure. The generated text is built only from
fixed templates and generated identifiers, never from parameter values.

Every sum is written `0.0 + a0 * x0 + a1 * x1 + ...` and Python evaluates it left to right:
the same IEEE operations in the same order as the built-in sum() over the products on
CPython 3.11 (0.0 plus each product in turn) and as a C loop that starts from 0.0. So
the kernels reproduced the former sum()-based cores bit for bit (checked when they replaced them).
"""
from __future__ import annotations

import linecache
from collections.abc import Callable, Sequence
from typing import Any


def dot(coefficients: Sequence[str], variables: Sequence[str]) -> str:
    """`0.0 + c0 * v0 + c1 * v1 + ...` as source text (names, not values)."""
    if len(coefficients) != len(variables):
        raise ValueError(f"dot of {len(coefficients)} coefficients with {len(variables)} variables")
    return " + ".join(["0.0", *(f"{c} * {v}" for c, v in zip(coefficients, variables))])


def names(prefix: str, count: int) -> list[str]:
    """prefix0, prefix1, ...: identifiers for the entries of a vector."""
    return [f"{prefix}{k}" for k in range(count)]


def compile_function(name: str, source: str) -> Callable[..., Any]:
    """Compile `source` (which defines the function `name`) and return that function.

    The text is registered with linecache, so tracebacks and inspect.getsource show it.
    """
    filename = f"<generated {name} {abs(hash(source)):x}>"
    linecache.cache[filename] = (len(source), None, source.splitlines(keepends=True), filename)
    namespace: dict[str, Any] = {}
    exec(compile(source, filename, "exec"), namespace)  # noqa: S102 (fixed templates)
    return namespace[name]

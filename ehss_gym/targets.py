"""One physics source, compiled for the CPU (numba.njit) and for CUDA (numba-cuda device functions).

The per-env physics (`ehss_gym.physics`, and the signals it evaluates, `ehss_gym.signals`) is written as plain
Python functions that call each other by their global names. `compile_for` compiles such a set with one
decorator: each function is copied with globals in which those names are the compiled versions, so the CPU copy
calls CPU code and the CUDA copy device code, from the same source lines, with no second copy of the physics.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from types import FunctionType
from typing import Any


def compile_for(functions: Iterable[Callable], jit: Callable[[FunctionType], Any],
                compiled: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Compile `functions` (plain functions, or numba dispatchers whose Python source is taken) with `jit`.

    Within the copies, every function's global name refers to its compiled version, and so does each name in
    `compiled` (functions compiled before for the same target). Returns name -> compiled function, `compiled`
    included. Compilation itself is lazy (at first call), as numba's always is.
    """
    result = dict(compiled or {})
    namespaces = []
    for f in functions:
        source = getattr(f, "py_func", f)
        namespace = dict(source.__globals__)
        copy = FunctionType(source.__code__, namespace, source.__name__, source.__defaults__)
        copy.__qualname__ = source.__qualname__
        copy.__doc__ = source.__doc__
        result[source.__name__] = jit(copy)
        namespaces.append(namespace)
    for namespace in namespaces:
        namespace.update(result)
    return result


def _nrt_off() -> dict[str, bool]:
    """numba's option to compile without reference counting, `_nrt=False`, where this numba has it: it is a
    private option (numba 0.68 has it), so a numba without it compiles with counting: slower, the same numbers."""
    try:
        from numba.core.cpu import CPUTargetOptions
    except ImportError:
        return {}
    return {"_nrt": False} if hasattr(CPUTargetOptions, "_nrt") else {}


#: keyword arguments of `numba.njit` for the CPU kernels: no reference counting where numba offers it
NRT_OFF = _nrt_off()


def cpu_jit(inline: Iterable[str] = ()) -> Callable[[FunctionType], Any]:
    """`numba.njit` (cached, without reference counting: the physics allocates nothing, see `ehss_gym.kernel`)
    for `compile_for`, inlining the functions named in `inline` into their callers (numba's IR inlining: the hot
    path stays one function with its values in registers)."""
    import numba

    names = set(inline)
    return lambda f: numba.njit(cache=True, **NRT_OFF, inline="always" if f.__name__ in names else "never")(f)

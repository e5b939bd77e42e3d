"""One physics source, compiled for the CPU (numba.njit) and for CUDA (numba-cuda device functions).

The per-env physics (`ehss_gym.physics`, and the signals it evaluates, `ehss_gym.signals`) is written as plain
Python functions that call each other by their global names. `compile_for` compiles such a set with one
decorator: each function is copied with globals in which those names are the compiled versions, so the CPU copy
calls CPU code and the CUDA copy device code, from the same source lines, with no second copy of the physics.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from types import FunctionType
from typing import Any

#: the source files whose code the compiled kernels are made of (a driver links the physics, which calls the signals,
#: and freezes the layout's rows as constants)
SOURCE_FILES = ("physics.py", "signals.py", "layout.py", "targets.py")


def _source_digest() -> str:
    here = Path(__file__).parent
    return hashlib.sha256(b"".join((here / name).read_bytes() for name in SOURCE_FILES)).hexdigest()


#: a digest of SOURCE_FILES' contents, part of every cached kernel's key (`keyed_cache`)
SOURCE_DIGEST = _source_digest()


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


def keyed_cache(dispatcher: Any) -> Any:
    """`dispatcher` (numba.njit(cache=True), not compiled yet) with its on-disk cache keyed on SOURCE_DIGEST too.

    numba keys a cached function on its own bytecode, and checks only its own file's time stamp: a driver in
    kernel.py would load stale machine code after an edit of physics.py or signals.py, whose code it holds. With
    the digest in the key, it compiles anew instead. Through numba's private cache class (numba 0.68's); a numba
    without it keeps its own key."""
    from numba.core.caching import FunctionCache

    class _Keyed(FunctionCache):
        def _index_key(self, sig, codegen):
            return super()._index_key(sig, codegen) + (SOURCE_DIGEST,)

    if type(getattr(dispatcher, "_cache", None)) is FunctionCache:
        dispatcher._cache = _Keyed(dispatcher.py_func)
    return dispatcher


def cpu_jit() -> Callable[[FunctionType], Any]:
    """`numba.njit` (cached under `keyed_cache`, without reference counting: the physics allocates nothing, see
    `ehss_gym.kernel`) for `compile_for`.

    Each function is compiled once, as a function of its own, and LLVM inlines it into its callers as it sees
    fit. Not numba's IR inlining (inline="always"): that types an inlined body anew at every call site, and
    inlining the physics into each driver made 3/4 of a cold start (~27 s of ~36 s for the single env on an idle
    2-core machine, again for each of the vector env's two drivers), for no faster step."""
    import numba

    return lambda f: keyed_cache(numba.njit(cache=True, **NRT_OFF)(f))

"""Where work runs: in this process, in local worker processes, or on Ray.

`run_tasks` is the one way ehss-gym runs work in parallel: the evaluator's episode chunks (`run_chunks`), the
sweeps' training runs (`agents.sweep.stages`) and `ehss-gym reproduce`'s runs all go through it, so every local
pool starts its workers the same way (`worker_context`).

`run_chunks` calls `ehss_gym.benchmark.runner.run_episodes` on chunks of scenario indices, and since that function
is per-env exact (see its module), every split gives per-episode results identical to one batch. Chunks are
contiguous slices; with `chunk=None` there is one chunk per worker (one batch when `workers=1`).
"""

from __future__ import annotations

import multiprocessing
import os
import re
import socket
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed, wait
from concurrent.futures.process import BrokenProcessPool
from functools import partial
from typing import Any, TypeVar

import numpy as np

from ..extras import require
from .runner import run_episodes
from .suite import Suite

BACKENDS = ("local", "ray")
#: how long a Ray head named by address may take to accept a connection [s]
RAY_CONNECT_TIMEOUT_S = 10.0
#: what the fork server of the local workers imports before it forks them (`worker_context`)
WORKER_PRELOAD = ("ehss_gym.benchmark.runner",)

T = TypeVar("T")

#: the local pools that `run_tasks(persistent=True)` keeps for the rest of the process, by size
_POOLS: dict[int, ProcessPoolExecutor] = {}


def split(indices: Sequence[int], workers: int, chunk: int | None) -> list[list[int]]:
    """Contiguous chunks of `indices`: `workers` of them, or of at most `chunk` indices each."""
    if not indices:
        return []
    n_chunks = workers if chunk is None else -(-len(indices) // chunk)
    return [part.tolist() for part in np.array_split(np.asarray(indices, dtype=int), min(n_chunks, len(indices)))]


def run_tasks(fn: Callable[..., T], tasks: Sequence[tuple[Any, ...]], workers: int = 1, backend: str = "local",
              address: str | None = None, shared: tuple[Any, ...] = (), label: str = "--backend ray",
              persistent: bool = False) -> Iterator[tuple[int, T]]:
    """Yield `(i, fn(*shared, *tasks[i]))` for every task, each as soon as it finishes.

    Args:
        fn: the work; a module-level (picklable) function unless it runs in this process.
        tasks: the per-task arguments, one tuple per task.
        workers: tasks run at once. 1 with the local backend runs them here, one after the other in their order
            (lazily: task i+1 starts when the caller asks for the next result). More start a local process pool
            (`worker_context`) of at most one process per task, or Ray tasks of one CPU each; their results come
            in the order they finish, so callers that need the tasks' order put them back by `i`.
        backend: "local" or "ray" (`ray.init(address=address)`; `address` None: the RAY_ADDRESS environment
            variable if set, else a local instance with `workers` CPUs, shut down afterwards; an address that
            accepts no connection is refused first, `check_reachable`).
        shared: arguments common to every task, put before each task's own; Ray puts them in its object store
            once.
        label: names the option in the message that the `ray` extra is missing.
        persistent: keep the local pool (one per size) for the next call in this process instead of starting
            one per call: the evaluator's, whose workers import torch for an SB3 zip (about 3 s a process, more
            than scoring one zip on a small suite takes) and keep it for the next. Not for work whose processes
            must start clean (training runs).

    An exception of `fn` is raised here as it was raised in the worker. Tasks not yet started are then
    cancelled (as when the caller stops iterating early); those running are waited for.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if not tasks:
        return
    if backend == "ray":
        yield from _run_ray(fn, shared, tasks, workers, address, label)
    elif workers == 1:
        for i, args in enumerate(tasks):
            yield i, fn(*shared, *args)
    elif persistent:
        pool = _POOLS.get(workers)
        if pool is None:
            pool = _POOLS[workers] = ProcessPoolExecutor(max_workers=workers, mp_context=worker_context())
        futures = {pool.submit(fn, *shared, *args): i for i, args in enumerate(tasks)}
        try:
            for future in as_completed(futures):
                yield futures[future], future.result()
        except BrokenProcessPool:
            del _POOLS[workers]  # a worker died: the next call starts a new pool
            raise
        finally:
            # this call's tasks only: those not started are cancelled, those running waited for
            for future in futures:
                future.cancel()
            wait(futures)
    else:
        pool = ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=worker_context())
        try:
            futures = {pool.submit(fn, *shared, *args): i for i, args in enumerate(tasks)}
            for future in as_completed(futures):
                yield futures[future], future.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def worker_context() -> multiprocessing.context.BaseContext:
    """How every local worker starts (`run_tasks`): forked from a fork server that has imported the episode runner
    and nothing else (`WORKER_PRELOAD`; spawned where there is no fork server). Forked from the calling process
    itself, they hung forever once it had loaded an SB3 policy: torch's thread pool does not survive a fork. The
    preload leaves torch out on purpose: classical policies never need it, and a worker that does (an SB3 zip, a
    training run) imports it after its fork, in a process of its own. The server is started once per process and
    keeps the preload it started with, so there is one preload for every caller; a pool costs a fork per worker,
    not an interpreter's start-up and imports."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(WORKER_PRELOAD))
    return context


def run_chunks(suite: Suite, policy: str, chunks: list[list[int]], workers: int = 1, backend: str = "local",
               address: str | None = None, on_steps: Callable[[int], None] | None = None
               ) -> Iterator[list[dict[str, Any]]]:
    """Yield the episodes of each chunk as it finishes (in any order when run in parallel), by `run_tasks`.

    Args:
        workers: processes (local) or Ray tasks run at once; 1 runs in this process.
        backend: "local" or "ray" (`ray.init(address=address)`; `address` None: the RAY_ADDRESS environment
            variable if set, else a local instance with `workers` CPUs).
        on_steps: called with a step count as the in-process run advances (progress bars).
    """
    fn = run_episodes
    if on_steps is not None and workers == 1 and backend == "local":
        fn = partial(run_episodes, progress=on_steps)
    for _, episodes in run_tasks(fn, [(policy, part) for part in chunks], workers, backend, address, (suite,),
                                 persistent=True):
        yield episodes


def _run_ray(fn: Callable[..., T], shared: tuple[Any, ...], tasks: Sequence[tuple[Any, ...]], workers: int,
             address: str | None, label: str) -> Iterator[tuple[int, T]]:
    ray = require("ray", "ray", label)
    started = not ray.is_initialized()
    if started:
        address = address or os.environ.get("RAY_ADDRESS")
        if address:
            check_reachable(address)
            ray.init(address=address)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(fn)
        refs = [ray.put(obj) for obj in shared]
        index = {task.remote(*refs, *args): i for i, args in enumerate(tasks)}
        pending = list(index)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield index[done[0]], ray.get(done[0])
    finally:
        if started:
            ray.shutdown()


def check_reachable(address: str, timeout: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """Refuse a Ray address "host:port" (or "ray://host:port") that accepts no TCP connection within `timeout`
    [s]: `ray.init` would otherwise retry for minutes. Other forms ("auto", "local") are left to Ray."""
    match = re.fullmatch(r"(?:ray://)?\[?([^\s\[\]/]+?)\]?:(\d+)", address.strip())
    if match is None:
        return
    host, port = match.group(1), int(match.group(2))
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError) else str(exc)
        raise RuntimeError(f"Ray cluster at {address!r} not reachable ({reason} within {timeout:g} s): start "
                           "it (`ray start --head`) or give the address of a running one (--ray-address, "
                           "RAY_ADDRESS)") from None

"""Where the episodes run: in this process, in local worker processes, or on Ray.

All three call `ehss_gym.benchmark.runner.run_episodes` on chunks of scenario indices, and since that function is
per-env exact (see its module), every split gives per-episode results identical to one batch. Chunks are
contiguous slices; with `chunk=None` there is one chunk per worker (one batch when `workers=1`).
"""

from __future__ import annotations

import multiprocessing
import os
import re
import socket
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

import numpy as np

from ..extras import require
from .runner import run_episodes
from .suite import Suite

BACKENDS = ("local", "ray")
#: how long a Ray head named by address may take to accept a connection [s]
RAY_CONNECT_TIMEOUT_S = 10.0


def split(indices: Sequence[int], workers: int, chunk: int | None) -> list[list[int]]:
    """Contiguous chunks of `indices`: `workers` of them, or of at most `chunk` indices each."""
    if not indices:
        return []
    n_chunks = workers if chunk is None else -(-len(indices) // chunk)
    return [part.tolist() for part in np.array_split(np.asarray(indices, dtype=int), min(n_chunks, len(indices)))]


def run_chunks(suite: Suite, policy: str, chunks: list[list[int]], workers: int = 1, backend: str = "local",
               address: str | None = None, on_steps: Callable[[int], None] | None = None
               ) -> Iterator[list[dict[str, Any]]]:
    """Yield the episodes of each chunk as it finishes (in any order when run in parallel).

    Args:
        workers: processes (local) or Ray tasks run at once; 1 runs in this process.
        backend: "local" or "ray" (`ray.init(address=address)`; `address` None: the RAY_ADDRESS environment
            variable if set, else a local instance with `workers` CPUs).
        on_steps: called with a step count as the in-process run advances (progress bars).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if backend == "ray":
        yield from _run_ray(suite, policy, chunks, workers, address)
    elif workers == 1:
        for part in chunks:
            yield run_episodes(suite, policy, part, progress=on_steps)
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=worker_context()) as pool:
            futures = [pool.submit(run_episodes, suite, policy, part) for part in chunks]
            for future in as_completed(futures):
                yield future.result()


def worker_context() -> multiprocessing.context.BaseContext:
    """How local workers start: forked from a fork server that has imported the episode runner and nothing else
    (spawned where there is no fork server). Forked from the evaluating process itself, they hung forever once it
    had loaded an SB3 policy: torch's thread pool does not survive a fork. The server is started once per
    process, so a pool costs a fork per worker, not an interpreter's start-up and imports."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["ehss_gym.benchmark.runner"])
    return context


def _run_ray(suite: Suite, policy: str, chunks: list[list[int]], workers: int, address: str | None
             ) -> Iterator[list[dict[str, Any]]]:
    yield from ray_imap(run_episodes, (suite,), [(policy, part) for part in chunks], workers, address, "--backend ray")


def ray_imap(fn: Callable[..., Any], shared: tuple[Any, ...], per_task: Sequence[tuple[Any, ...]], workers: int,
             address: str | None, label: str) -> Iterator[Any]:
    """Yield `fn(*shared, *args)` for every `args` of `per_task` as its Ray task (one CPU each) finishes.

    `shared` is put in Ray's object store once; `ray.init(address=address)` (None: the RAY_ADDRESS environment
    variable if set, else a local instance with `workers` CPUs, shut down afterwards); an address that accepts
    no connection is refused first (`check_reachable`). `label` names the option in the missing-extra message.
    """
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
        pending = [task.remote(*refs, *args) for args in per_task]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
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

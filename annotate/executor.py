"""Run the map step over inputs in order: in process, in a local process pool, or on Ray.

Results come back in input order whatever finishes first, and at most `window` inputs are in
flight, so memory stays bounded by a few inputs however many there are.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any, TypeVar

from annotate.errors import AnnotateError

CHUNK = 4  # inputs per pool task
T = TypeVar("T")
R = TypeVar("R")


def ordered_map(
    fn: Callable[..., R],
    items: Iterable[T],
    *args: Any,
    workers: int = 1,
    executor: str = "local",
    ray_address: str | None = None,
) -> Iterator[R]:
    """`fn(item, *args)` for every item, yielded in item order."""
    if executor == "ray":
        yield from _ray_map(fn, items, args, workers, ray_address)
    elif workers <= 1:
        for item in items:
            yield fn(item, *args)
    else:
        yield from _pool_map(fn, items, args, workers)


def _run_chunk(fn: Callable[..., R], chunk: list[T], args: tuple[Any, ...]) -> list[R]:
    return [fn(item, *args) for item in chunk]


def _chunks(items: Iterable[T], size: int) -> Iterator[list[T]]:
    chunk: list[T] = []
    for item in items:
        chunk.append(item)
        if len(chunk) == size:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def _pool_map(fn: Callable[..., R], items: Iterable[T], args: tuple[Any, ...], workers: int
              ) -> Iterator[R]:
    # A few inputs per task: one round trip (and one pickling of `args`) per chunk instead of
    # per input, which is most of the pool's overhead on many small demos.
    window = 2 * workers
    with ProcessPoolExecutor(max_workers=workers) as pool:
        pending: deque[Future[list[R]]] = deque()
        for chunk in _chunks(items, CHUNK):
            pending.append(pool.submit(_run_chunk, fn, chunk, args))
            if len(pending) >= window:
                yield from pending.popleft().result()
        while pending:
            yield from pending.popleft().result()


def _ray_map(
    fn: Callable[..., R],
    items: Iterable[T],
    args: tuple[Any, ...],
    workers: int,
    address: str | None,
) -> Iterator[R]:
    try:
        import ray
    except ImportError as err:
        raise AnnotateError("--executor ray needs Ray: pip install 'sce-toolkit[ray]'") from err
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(fn)
        shared = [ray.put(a) for a in args]
        window = 2 * max(1, workers)
        pending: deque[Any] = deque()
        for item in items:
            pending.append(remote.remote(item, *shared))
            if len(pending) >= window:
                yield ray.get(pending.popleft())
        while pending:
            yield ray.get(pending.popleft())
    finally:
        if started_here:
            ray.shutdown()

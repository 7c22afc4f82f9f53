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


def _pool_map(fn: Callable[..., R], items: Iterable[T], args: tuple[Any, ...], workers: int
              ) -> Iterator[R]:
    window = 2 * workers
    with ProcessPoolExecutor(max_workers=workers) as pool:
        pending: deque[Future[R]] = deque()
        for item in items:
            pending.append(pool.submit(fn, item, *args))
            if len(pending) >= window:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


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

"""The one Dask path of the studies: a :class:`distributed.LocalCluster` on this machine (one
single-threaded worker process per core) or an existing cluster at ``tcp://HOST:PORT``, the
same code either way, and a progress line with an ETA.

Tasks receive plain data and return plain data; each worker derives what it needs once and
keeps it (:mod:`modelgen.study.cases`), so the model reaches a worker once, not once per task.
Workers of a remote cluster need modelgen installed (the same version).
"""

from __future__ import annotations

import logging
import math
import os
import re
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TextIO

from ..errors import ModelgenError

#: The most worker processes of a local cluster.
MAX_WORKERS = 256
#: Seconds to wait for a scheduler to answer.
CONNECT_TIMEOUT = 20
#: Seconds between progress lines when standard error is not a terminal.
PROGRESS_SECONDS = 5.0

_ADDRESS = re.compile(r"(tcp|tls)://[A-Za-z0-9.\-\[\]:]{1,255}:\d{1,5}\Z")


class ClusterError(ModelgenError):
    """The Dask cluster cannot be reached or started."""


def local_workers() -> int:
    """One worker per core this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def check_cluster(scheduler: str | None, workers: int | None) -> None:
    """Check the options of :func:`dask_client` before any work; raises
    :class:`ClusterError`."""
    if scheduler is not None:
        check_address(scheduler)
        if workers is not None:
            raise ClusterError("--workers is for the local cluster; a cluster at --scheduler "
                               "has its own workers")
    elif workers is not None and not 1 <= int(workers) <= MAX_WORKERS:
        raise ClusterError(f"--workers: expected 1 to {MAX_WORKERS}, got {workers}")


def check_address(address: str) -> str:
    """A scheduler address ``tcp://HOST:PORT`` (or ``tls://``), checked; raises
    :class:`ClusterError`."""
    if not _ADDRESS.match(address) or not 0 < int(address.rsplit(":", 1)[1]) < 65536:
        raise ClusterError(f"--scheduler: expected tcp://HOST:PORT, got {address[:80]!r}")
    return address


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A :class:`distributed.Client`: connected to ``scheduler`` when given, else to a new
    local cluster of ``workers`` processes (default :func:`local_workers`), closed after."""
    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.ERROR)
    check_cluster(scheduler, workers)
    if scheduler is not None:
        address = check_address(scheduler)
        try:
            client = Client(address, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"--scheduler {address}: cannot connect ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = local_workers() if workers is None else int(workers)
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


class Progress:
    """``label: 12/64 (3 not stable), 2.1/s, ETA 0:17`` on standard error (``flagged``
    names what the count in brackets counts): rewritten in place
    on a terminal, else a line every :data:`PROGRESS_SECONDS`."""

    def __init__(self, label: str, total: int, stream: TextIO | None = None, *,
                 flagged: str = "not stable") -> None:
        self.label, self.total, self.flagged_label = label, total, flagged
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done = self.flagged = 0
        self.start = self._last = time.monotonic()

    def line(self) -> str:
        elapsed = time.monotonic() - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = _clock(left / rate) if rate > 0 else "?"
        return (f"{self.label}: {self.done}/{self.total} "
                f"({self.flagged} {self.flagged_label}), "
                f"{rate:.2f}/s, ETA {eta}")

    def step(self, flagged: bool = False) -> None:
        self.done += 1
        self.flagged += int(flagged)
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r" + self.line() + "\033[K")
            self.stream.flush()
        elif now - self._last >= PROGRESS_SECONDS:
            self._last = now
            print(self.line(), file=self.stream)

    def close(self) -> None:
        elapsed = time.monotonic() - self.start
        end = "\r" if self.tty else ""
        clear = "\033[K" if self.tty else ""
        print(f"{end}{self.label}: {self.done}/{self.total} in {_clock(elapsed)} "
              f"({self.flagged} {self.flagged_label}){clear}", file=self.stream)


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"
    return f"{s // 60}:{s % 60:02d}"


def run_tasks(client: Any, func: Callable[[Any], Any], items: Sequence[Any], *,
              keys: Sequence[str], on_result: Callable[[int, Any], None],
              on_error: Callable[[int, BaseException], None],
              limit: int | None = None) -> int:
    """Run ``func(item)`` for every item on ``client``'s workers; ``on_result(i, value)`` or
    ``on_error(i, exception)`` (a task whose worker died, say) is called in the order the
    tasks finish. ``keys`` name the tasks (unique). With ``limit`` stop after that many and
    cancel the rest (as if the sweep were killed). Returns how many finished."""
    from distributed import as_completed

    if not items:
        return 0
    futures = [client.submit(func, item, key=key, pure=False)
               for item, key in zip(items, keys, strict=True)]
    index = {f.key: i for i, f in enumerate(futures)}
    finished = 0
    try:
        for future in as_completed(futures):
            i = index[future.key]
            try:
                value = future.result()
            except Exception as exc:  # noqa: BLE001 - a task that failed is reported
                on_error(i, exc)
            else:
                on_result(i, value)
            finished += 1
            if limit is not None and finished >= limit:
                break
    finally:
        client.cancel([f for f in futures if not f.done()])
    return finished


__all__ = ["ClusterError", "Progress", "check_address", "check_cluster", "dask_client",
           "local_workers", "run_tasks"]

"""The one way sculptcam uses several cores: forked worker processes.

- `pmap(fn, items, workers)` is ``[fn(x) for x in items]``, computed by up to
  ``workers`` forked processes that take the items one at a time; the results
  come back pickled, in input order.
- `Background(fn, *args)` runs one ``fn(*args)`` in a forked process while the
  caller goes on; ``result()`` waits for its value (or raises its exception).

``workers=None`` means every core this process may run on (`default_workers`);
``1`` computes in the calling process. The workers inherit ``fn``, ``items`` and
``args`` through the fork (never pickled: a planning context is large and
read-only), so the same code runs on the same inputs and a result is the same,
to the bit, for any worker count (the tests run the stages with 1, 2 and 3
workers and compare).

Work is forked only where that can help: fork available, two or more workers,
and not already inside a daemonic worker (which may not have children); else
it runs in the calling process. Every worker dies with its parent: it asks the
kernel for SIGKILL when the parent exits (Linux ``PR_SET_PDEATHSIG``) and also
watches the parent's pid, so a killed run leaves no worker behind.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import multiprocessing.connection
import os
import pickle
import signal
import threading
import traceback

from sculptcam.errors import SculptcamError

#: fewest items `pmap` forks for (by default)
MIN_ITEMS = 6
#: seconds between liveness checks while waiting for a worker
POLL_S = 0.05
#: Linux prctl option: the signal a process gets when its parent exits
_PR_SET_PDEATHSIG = 1


def default_workers() -> int:
    """Every core this process may run on (its CPU affinity)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def resolve(workers: int | None) -> int:
    """A worker count: ``None`` → `default_workers`; at least 1."""
    if workers is None:
        return default_workers()
    return max(1, int(workers))


def can_fork(workers: int | None = None) -> bool:
    """Whether work forks here: fork available, ≥ 2 workers, not in a daemonic worker."""
    return (
        resolve(workers) >= 2
        and "fork" in mp.get_all_start_methods()
        and not mp.current_process().daemon
    )


def _die_with_parent(parent: int) -> None:
    """In a worker: SIGKILL when the parent exits (prctl), or when it is seen gone."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)

    def watch():
        while True:
            if os.getppid() != parent:
                os._exit(1)
            threading.Event().wait(1.0)

    threading.Thread(target=watch, daemon=True).start()
    # a worker leaves SIGINT / SIGTERM to its parent, which stops it
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _failure(exc: BaseException):
    """An exception as it travels back: itself, with the worker's traceback as a note."""
    if not isinstance(exc, SculptcamError):
        exc.add_note("in a forked worker:\n" + traceback.format_exc())
    return ("error", exc)


def _send(conn, message) -> None:
    try:
        conn.send(message)
    except (pickle.PicklingError, TypeError, AttributeError, ValueError) as exc:
        # the value or the error did not pickle
        what = message[1]
        text = f"{type(what).__name__}: {what}" if message[0] == "error" else repr(exc)
        conn.send(("lost", text))


def _map_worker(parent, fn, items, tasks, conn):
    _die_with_parent(parent)
    try:
        while True:
            i = tasks.get()
            if i is None:
                break
            try:
                _send(conn, (i, ("ok", fn(items[i]))))
            except BaseException as exc:  # noqa: BLE001 - every error travels back
                _send(conn, (i, _failure(exc)))
                break
    finally:
        conn.close()


def pmap(
    fn,
    items,
    workers: int | None = None,
    min_items: int = MIN_ITEMS,
    on_result=None,
    first_here: bool = False,
):
    """``[fn(x) for x in items]`` over forked workers where that helps (module docstring).

    Parameters
    ----------
    fn : callable(item)
    items : iterable
    workers : int or None, processes at most (None: every core)
    min_items : fewer items than this are computed here
    on_result : callable(index, value) or None, called here as each result arrives
        (in completion order; the returned list is in input order)
    first_here : compute the first item in this process before forking, so that
        what it compiles or caches (numba kernels) is inherited by every worker
        instead of being compiled in each

    Returns
    -------
    list, ``fn(x)`` for every item, in order

    Raises
    ------
    The first exception ``fn`` raised (the same object, pickled back), or
    `SculptcamError` when a worker ended without a result.
    """
    items = list(items)
    n = min(resolve(workers), len(items))
    if n < 2 or len(items) < min_items or not can_fork(n):
        out = []
        for i, x in enumerate(items):
            out.append(fn(x))
            if on_result is not None:
                on_result(i, out[-1])
        return out
    results: dict = {}
    start = 0
    if first_here:
        results[0] = fn(items[0])
        if on_result is not None:
            on_result(0, results[0])
        start = 1
    ctx = mp.get_context("fork")
    tasks = ctx.SimpleQueue()
    for i in range(start, len(items)):
        tasks.put(i)
    for _ in range(n):
        tasks.put(None)
    procs, conns = [], []
    try:
        for _ in range(n):
            recv, send = ctx.Pipe(duplex=False)
            proc = ctx.Process(
                target=_map_worker, args=(os.getpid(), fn, items, tasks, send), daemon=True
            )
            proc.start()
            send.close()
            procs.append(proc)
            conns.append(recv)
        live = list(zip(procs, conns, strict=True))
        while len(results) < len(items):
            if not live:
                raise SculptcamError(
                    f"a worker process ended without a result ({len(items) - len(results)} "
                    "items left)"
                )
            ready = mp.connection.wait([c for _, c in live], timeout=POLL_S)
            for conn in ready:
                try:
                    i, (kind, value) = conn.recv()
                except EOFError:
                    live = [(p, c) for p, c in live if c is not conn]
                    continue
                if kind == "error":
                    raise value
                if kind == "lost":
                    raise SculptcamError(f"a worker's result was lost: {value}")
                results[i] = value
                if on_result is not None:
                    on_result(i, value)
            if not ready:
                live = [(p, c) for p, c in live if p.is_alive() or c.poll()]
        return [results[i] for i in range(len(items))]
    finally:
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
            proc.join()
        for conn in conns:
            conn.close()


def _background_child(parent, conn, fn, args):
    _die_with_parent(parent)
    try:
        message = ("ok", fn(*args))
    except BaseException as exc:  # noqa: BLE001 - every error travels back to the parent
        message = _failure(exc)
    try:
        _send(conn, message)
    finally:
        conn.close()


class Background:
    """``fn(*args)`` in a forked worker while the caller goes on; ``result()`` is its value.

    ``result()`` waits for the worker and returns its value, or raises the
    exception it raised — the same exception object, pickled back (a
    `SculptcamError` keeps its message and exit code; another exception gets the
    worker's traceback as a note). A worker that ends without a result (killed,
    ``os._exit``) raises a `SculptcamError` naming the work and the exit code;
    the wait checks the worker's liveness, so it never hangs on a dead worker.
    Where work does not fork (`can_fork`), ``result()`` computes ``fn(*args)``
    here, so the value and the error are those of the plain call either way.

    ``cancel()`` stops a worker whose result is no longer wanted: it is
    terminated and joined. Work that writes files must therefore write them
    where a cancelled worker leaves nothing visible.

    Parameters
    ----------
    fn : callable; args : its arguments (inherited by the fork, never pickled)
    what : str, words for the work in the error of a worker that died
    fork : bool, whether to fork (the caller's ``can_fork(workers)``); it does only
        where fork is available and this is not a daemonic worker
    """

    def __init__(self, fn, *args, what: str = "background work", fork: bool = True):
        self.fn, self.args, self.what = fn, args, what
        self.proc = None
        self._outcome = None
        if not (fork and can_fork(2)):
            return
        ctx = mp.get_context("fork")
        self.conn, send = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(
            target=_background_child, args=(os.getpid(), send, fn, args), daemon=True
        )
        self.proc.start()
        send.close()

    @property
    def forked(self) -> bool:
        return self.proc is not None

    def _wait(self):
        if self.proc is None:
            try:
                return ("ok", self.fn(*self.args))
            except BaseException as exc:  # noqa: BLE001 - re-raised by result()
                return ("error", exc)
        message = None
        while not self.conn.poll(POLL_S):
            if not self.proc.is_alive():
                break
        if self.conn.poll():
            try:
                message = self.conn.recv()
            except EOFError:
                message = None
        self.conn.close()
        self.proc.join()
        if message is None:
            return (
                "error",
                SculptcamError(
                    f"{self.what}: the worker process ended without a result "
                    f"(exit code {self.proc.exitcode})"
                ),
            )
        if message[0] == "lost":
            return ("error", SculptcamError(f"{self.what}: {message[1]}"))
        return message

    def result(self):
        """The value of ``fn(*args)``, or its exception raised here."""
        if self._outcome is None:
            self._outcome = self._wait()
            self.fn = self.args = None
        kind, value = self._outcome
        if kind == "error":
            raise value
        return value

    def cancel(self) -> None:
        """Stop the worker if it still runs (its result is dropped)."""
        if self._outcome is not None:
            return
        if self.proc is not None:
            if self.proc.is_alive():
                self.proc.terminate()
            self.proc.join()
            self.conn.close()
        self._outcome = ("error", SculptcamError(f"{self.what}: cancelled"))
        self.fn = self.args = None

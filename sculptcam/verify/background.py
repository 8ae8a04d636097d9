"""One piece of work in a forked process while this one goes on: `Background`.

``Background(fn, *args)`` starts ``fn(*args)`` in a forked worker (when fork is
available, there are two cores and this is not already a daemonic worker:
`sculptcam.parallel.workers`); ``result()`` waits for it and returns its value,
or raises the exception it raised — the same exception object, pickled back
(a `SculptcamError` keeps its message and exit code; another exception gets
the worker's traceback as a note). A worker that ends without a result (killed,
``os._exit``) raises a `SculptcamError` naming the work and the exit code; the
wait checks the worker's liveness, so it never hangs on a dead worker.
Without fork (or ``fork=False``), ``result()`` computes ``fn(*args)`` here, so
the value and the error are those of the plain call either way.

``cancel()`` stops a worker whose result is no longer wanted (the run failed
elsewhere): it is terminated and joined. Work that writes files must therefore
write them where a cancelled worker leaves nothing visible (`sculptcam.run`
draws pictures into a staging folder and moves them into place itself).
"""

from __future__ import annotations

import multiprocessing as mp
import traceback

from sculptcam.errors import SculptcamError

#: seconds between liveness checks while waiting for a worker
POLL_S = 0.05


def can_fork() -> bool:
    """Whether `Background` forks here (`sculptcam.parallel.workers` ≥ 2)."""
    from sculptcam.parallel import workers

    return workers() >= 2


def _child(conn, fn, args):
    try:
        message = ("ok", fn(*args))
    except BaseException as exc:  # noqa: BLE001 - every error travels back to the parent
        if not isinstance(exc, SculptcamError):
            exc.add_note("in a forked worker:\n" + traceback.format_exc())
        message = ("error", exc)
    try:
        conn.send(message)
    except Exception as exc:  # noqa: BLE001 - the value or the error did not pickle
        what = message[1]
        text = f"{type(what).__name__}: {what}" if message[0] == "error" else repr(exc)
        conn.send(("lost", text))
    finally:
        conn.close()


class Background:
    """``fn(*args)`` in a forked worker; ``result()`` is its value (module docstring).

    Parameters
    ----------
    fn : callable; args : its arguments (inherited by the fork, never pickled)
    what : str, words for the work in the error of a worker that died
    fork : bool, optional; default `can_fork()`
    """

    def __init__(self, fn, *args, what: str = "background work", fork: bool | None = None):
        self.fn, self.args, self.what = fn, args, what
        self.proc = None
        self._outcome = None
        if fork is None:
            fork = can_fork()
        if not fork:
            return
        ctx = mp.get_context("fork")
        self.conn, send = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_child, args=(send, fn, args), daemon=True)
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

"""Ctrl-C and SIGTERM in a command: while an :class:`Interrupts` block is
open, either signal raises ``KeyboardInterrupt`` at any moment, even where
the parent process asked to ignore them (a job started in the background),
and the block remembers which arrived, for the exit status and for the
engine's ``stop`` checks.

Python runs a signal's handler in the main thread at the next bytecode, in
whatever code runs there, and libraries drop what it raises in some of
them: a garbage-collection callback (JAX registers one), a finaliser or a
weak reference's callback report it as unraisable; a bare ``except:``
(JAX's tracing has several) ends it. So once a signal came, a thread
watches the main thread while the block is open: whenever the main thread
runs on with no ``KeyboardInterrupt`` being raised or handled, it sends the
signal again, until the block is left.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable
from typing import Self

SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: How often the watching thread looks at the main thread.
WATCH_S = 0.02


class Interrupts:
    """``with Interrupts() as caught:``: SIGINT and SIGTERM raise
    ``KeyboardInterrupt`` inside the block, until it is left; the handlers
    before it are restored on leaving. Outside the main thread it installs
    nothing.

    Args:
      last: the block is the program's last work (a command line's): after
        it, until the process ends, either signal exits at once with its
        status (:func:`leave`), saying that the work was done, instead of
        meeting the handlers from before the block.
    """

    def __init__(self, last: bool = False):
        #: The signals received in the block, in order (empty: none yet).
        self.signalled: list[int] = []
        self._last = last
        self._before: dict = {}
        self._hook_before: Callable | None = None
        self._main = 0  # the thread that opened the block
        self._open = threading.Event()  # set while the block is open
        self._left = threading.Event()  # set once the block is left
        self._resent: int | None = None  # a signal sent again, not yet handled
        self._watcher: threading.Thread | None = None

    def _on_signal(self, signum, frame):
        if self._resent == signum:
            self._resent = None
        else:
            self.signalled.append(signum)
        if not self._open.is_set():  # the block is being left
            return
        if self._watcher is None:
            self._watcher = threading.Thread(target=self._watch, daemon=True)
            self._watcher.start()
        raise KeyboardInterrupt

    def _watch(self) -> None:
        while not self._left.wait(WATCH_S):
            if self._resent is None and not _interrupt_in(self._main):
                self._resent = self.signalled[-1]
                signal.pthread_kill(self._main, self._resent)

    def _unraisable(self, unraisable) -> None:
        if self.signalled and issubclass(unraisable.exc_type, KeyboardInterrupt):
            return  # dropped by a callback: the watching thread sends the signal again
        (self._hook_before or sys.__unraisablehook__)(unraisable)

    def __enter__(self) -> Self:
        self.signalled.clear()
        self._main = threading.get_ident()
        self._resent, self._watcher = None, None
        for sig in SIGNALS:
            try:
                self._before[sig] = signal.signal(sig, self._on_signal)
            except ValueError:  # not the main thread
                pass
        if self._before:
            self._hook_before, sys.unraisablehook = sys.unraisablehook, self._unraisable
            self._left.clear()
            self._open.set()
        return self

    def __exit__(self, *exc) -> None:
        self._open.clear()
        self._left.set()
        before, self._before = self._before, {}
        if not before:
            return
        if self._watcher is not None:
            self._watcher.join()
        for sig, handler in before.items():
            signal.signal(sig, _exit_done if self._last else handler)
        sys.unraisablehook = self._hook_before or sys.__unraisablehook__
        self._hook_before = None

    def stop(self) -> bool:
        """True once a signal arrived."""
        return bool(self.signalled)

    @property
    def exit_code(self) -> int:
        """The interrupted command's exit status: 143 after SIGTERM, else 130."""
        return code_of(signal.SIGTERM if signal.SIGTERM in self.signalled else signal.SIGINT)


def _interrupt_in(thread: int) -> bool:
    """Whether ``thread`` is raising or handling a KeyboardInterrupt now."""
    exc: object = sys._current_exceptions().get(thread)
    if isinstance(exc, tuple):  # Python 3.11: sys.exc_info()'s triple
        exc = exc[1]
    return isinstance(exc, KeyboardInterrupt)


def code_of(signum: int) -> int:
    """A command's exit status after signal ``signum``: 128 + its number
    (130 for SIGINT, 143 for SIGTERM), as a shell reports a process the
    signal ended."""
    return 128 + signum


def _exit_done(signum, frame):
    print("\ninterrupted as it ended; its work was done", file=sys.stderr)
    leave(code_of(signum))


def leave(code: int) -> None:
    """Exits at once with ``code``, after flushing stdout and stderr: an
    interrupted XLA computation may still be running on its threads, and the
    interpreter's shutdown can crash under it; the results folder is
    consistent by then, so the process leaves without that shutdown."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more can be said
            pass
    os._exit(code)

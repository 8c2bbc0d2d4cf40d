"""Ctrl-C and SIGTERM during a sweep: while an :class:`Interrupts` block is
open, either signal raises ``KeyboardInterrupt`` at any moment, even where
the parent process asked to ignore them (a job started in the background),
and the block remembers which arrived, for the exit status and for the
engine's ``stop`` checks (an interrupt that a library swallowed still
stops the sweep).
"""

from __future__ import annotations

import os
import signal
import sys
from typing import Self

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupts:
    """``with Interrupts() as caught:``: SIGINT and SIGTERM raise
    ``KeyboardInterrupt`` inside the block; the handlers before it are
    restored on leaving. Outside the main thread it installs nothing."""

    def __init__(self):
        #: The signals received in the block, in order (empty: none yet).
        self.signalled: list[int] = []
        self._before: dict = {}

    def _on_signal(self, signum, frame):
        self.signalled.append(signum)
        raise KeyboardInterrupt

    def __enter__(self) -> Self:
        self.signalled.clear()
        for sig in SIGNALS:
            try:
                self._before[sig] = signal.signal(sig, self._on_signal)
            except ValueError:  # not the main thread
                pass
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._before.items():
            signal.signal(sig, handler)
        self._before.clear()

    def stop(self) -> bool:
        """True once a signal arrived."""
        return bool(self.signalled)

    @property
    def exit_code(self) -> int:
        """The interrupted command's exit status: 143 after SIGTERM, else 130."""
        return 143 if signal.SIGTERM in self.signalled else 130


def leave(code: int) -> None:
    """Exits at once with ``code``, after flushing stdout and stderr: an
    interrupted XLA computation may still be running on its threads, and the
    interpreter's shutdown can crash under it; the results folder is
    consistent by then, so the process leaves without that shutdown."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)

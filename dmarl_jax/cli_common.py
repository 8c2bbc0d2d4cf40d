"""What the command lines share: an argument parser whose errors are one
line, argument types for bounded integers and positive numbers, and the
command's ``main`` (exit statuses, interrupts)."""

from __future__ import annotations

import argparse
import logging
import math
import sys

from dmarl_jax.engine import interrupts


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (``error: ...``,
    with a pointer to ``--help``), exit code 2, no usage dump."""

    def error(self, message):
        print(f"error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def shown(text: str, most: int = 40) -> str:
    """``text`` as a message quotes it: whole up to ``most`` characters,
    else its start and its length (an integer of 5,000 digits is one line)."""
    return repr(text) if len(text) <= most else f"{text[: most // 2]!r}... ({len(text):,} characters)"


def int_in(low: int, high: int | None = None):
    """An argparse ``type``: an integer from ``low`` to ``high`` (no upper
    bound for None); anything else is refused naming the allowed range."""
    allowed = f"an integer >= {low}" if high is None else f"an integer from {low} to {high}"

    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {shown(text)}") from None
        if v < low or (high is not None and v > high):
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {shown(text)}")
        return v

    parse.__name__ = "integer"  # argparse names the type in some messages
    return parse


def positive_float(text):
    """An argparse ``type``: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {shown(text)}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {shown(text)}")
    return v


def command(parse_args, run, interrupted: str):
    """A command's ``main(argv=None) -> exit status``: ``parse_args(argv)``
    (its errors exit 2, ``--help`` 0), then ``run(args)``. Ctrl-C or SIGTERM
    at any moment prints ``error: interrupted; <interrupted>`` and gives 130
    or 143 (:class:`~dmarl_jax.engine.interrupts.Interrupts`: also where a
    library dropped the interrupt).

    Called with no ``argv``, as the program (``python -m``, a console
    script), ``main`` leaves at once after an interrupt
    (:func:`~dmarl_jax.engine.interrupts.leave`: an interrupted computation
    may still run on XLA's threads), and a signal after its work exits with
    the signal's status too; called with a list it returns the status.
    """

    def main(argv=None) -> int:
        program = argv is None
        # matplotlib logs to stderr (the font cache it builds on its first import in a fresh environment,
        # fonts it cannot find), and a --quiet command writes nothing there. A command's setting, not the
        # library's: importing dmarl_jax changes no logger.
        logging.getLogger("matplotlib").setLevel(logging.ERROR)
        caught = interrupts.Interrupts(last=program)
        try:
            with caught:
                try:
                    args = parse_args(sys.argv[1:] if program else argv)
                except SystemExit as stop:
                    return exit_code(stop)
                code = run(args)
        except KeyboardInterrupt:
            code = None
        if code is not None and not caught.stop():
            return code
        # caught.stop() with a status: the signal came as the work ended.
        print(f"error: interrupted; {interrupted if code is None else 'its work was done'}", file=sys.stderr)
        if program:
            interrupts.leave(caught.exit_code)
        return caught.exit_code

    return main


def exit_code(stop: SystemExit) -> int:
    """The exit status a SystemExit carries (argparse: 0 for --help, 2 for
    an error)."""
    code = stop.code
    return code if isinstance(code, int) else (0 if code is None else 2)

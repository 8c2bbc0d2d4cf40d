"""What the command lines share: an argument parser whose errors are one
line, and argument types for bounded integers and positive numbers."""

from __future__ import annotations

import argparse
import math
import sys


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (``error: ...``,
    with a pointer to ``--help``), exit code 2, no usage dump."""

    def error(self, message):
        print(f"error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def int_in(low: int, high: int | None = None):
    """An argparse ``type``: an integer from ``low`` to ``high`` (no upper
    bound for None); anything else is refused naming the allowed range."""
    allowed = f"an integer >= {low}" if high is None else f"an integer from {low} to {high}"

    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {text!r}") from None
        if v < low or (high is not None and v > high):
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {text!r}")
        return v

    parse.__name__ = "integer"  # argparse names the type in some messages
    return parse


def positive_float(text):
    """An argparse ``type``: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return v


def command(parse_args, run, interrupted: str):
    """A command's ``main(argv=None) -> exit status``: ``parse_args(argv)``
    (its errors exit 2, ``--help`` 0), then ``run(args)``; Ctrl-C prints
    ``error: interrupted; <interrupted>`` and exits 130."""

    def main(argv=None) -> int:
        try:
            args = parse_args(sys.argv[1:] if argv is None else argv)
        except SystemExit as stop:
            return exit_code(stop)
        try:
            return run(args)
        except KeyboardInterrupt:
            print(f"error: interrupted; {interrupted}", file=sys.stderr)
            return 130

    return main


def exit_code(stop: SystemExit) -> int:
    """The exit status a SystemExit carries (argparse: 0 for --help, 2 for
    an error)."""
    code = stop.code
    return code if isinstance(code, int) else (0 if code is None else 2)

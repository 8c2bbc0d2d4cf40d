"""Ctrl-C and SIGTERM inside an Interrupts block: KeyboardInterrupt at once,
again where a library dropped it, the exit status of the signal that came,
the handlers before restored."""

import gc
import os
import signal
import sys
import threading
import time

import pytest

import dmarl_jax
from dmarl_jax.engine import interrupts


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_interrupts_and_names_its_exit_status(sig, code):
    before = {s: signal.getsignal(s) for s in interrupts.SIGNALS}
    with pytest.raises(KeyboardInterrupt), interrupts.Interrupts() as caught:
        assert not caught.stop()
        os.kill(os.getpid(), sig)
        time.sleep(5)  # the handler raises at once
        pytest.fail("the signal did not interrupt")
    assert caught.signalled == [sig] and caught.stop() and caught.exit_code == code
    assert {s: signal.getsignal(s) for s in interrupts.SIGNALS} == before


def test_a_signal_the_parent_ignored_still_interrupts():
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with pytest.raises(KeyboardInterrupt), interrupts.Interrupts():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, old)


def test_outside_the_main_thread_nothing_is_installed():
    seen = []

    def work():
        with interrupts.Interrupts() as caught:
            seen.append(caught.stop())

    t = threading.Thread(target=work)
    t.start()
    t.join()
    assert seen == [False]


def _gc_callback_drops_it(sig):
    """A garbage-collection callback (as JAX registers) in which the signal's
    handler runs: what it raises is reported as unraisable and dropped."""
    fired = []

    def callback(phase, info):
        if phase == "start" and not fired:
            fired.append(phase)
            os.kill(os.getpid(), sig)
            for _ in range(10_000):  # the handler runs here
                pass

    gc.callbacks.append(callback)
    try:
        gc.collect()
    finally:
        gc.callbacks.remove(callback)
    assert fired


def _a_bare_except_drops_it(sig):
    """Library code that ends whatever it catches (JAX's tracing has such)."""
    try:
        os.kill(os.getpid(), sig)
        time.sleep(5)
    except:  # noqa: E722
        pass


@pytest.mark.parametrize("drop", [_gc_callback_drops_it, _a_bare_except_drops_it])
@pytest.mark.parametrize("sig", interrupts.SIGNALS)
def test_an_interrupt_a_library_dropped_comes_again(drop, sig, capsys):
    before = sys.unraisablehook
    with pytest.raises(KeyboardInterrupt), interrupts.Interrupts() as caught:
        drop(sig)
        time.sleep(5)  # the signal comes again at once
        pytest.fail("the dropped interrupt did not come again")
    assert caught.signalled == [sig] and caught.exit_code == 128 + sig
    assert "Exception ignored" not in capsys.readouterr().err and sys.unraisablehook is before


def test_other_unraisable_exceptions_are_reported_as_before():
    seen = []
    old, sys.unraisablehook = sys.unraisablehook, seen.append
    try:
        with interrupts.Interrupts():

            class Broken:
                def __del__(self):
                    raise ValueError("in a finaliser")

            Broken()
        assert [type(u.exc_value) for u in seen] == [ValueError]
    finally:
        sys.unraisablehook = old


def test_after_the_block_nothing_is_sent_again():
    with pytest.raises(KeyboardInterrupt), interrupts.Interrupts() as caught:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)
    time.sleep(10 * interrupts.WATCH_S)  # no interrupt comes after the block
    assert caught.signalled == [signal.SIGINT]


@pytest.mark.parametrize(
    "argv0,orig,expected",
    [
        ("-m", ["python", "-m", "dmarl_jax.baselines.ppo", "--seeds", "2"], True),
        ("-m", ["python", "-X", "importtime", "-mdmarl_jax.sweep"], True),
        ("-m", ["python", "-m", "dmarl_jax"], True),
        ("-m", ["python", "-m", "dmarl_jaxish.tool"], False),
        ("-m", ["python", "-m", "pytest", "-x"], False),
        ("/usr/bin/dmarl-control", ["python", "/usr/bin/dmarl-control"], True),
        ("script.py", ["python", "script.py"], False),
    ],
)
def test_the_package_catches_signals_while_a_command_loads_only(monkeypatch, argv0, orig, expected):
    monkeypatch.setattr(sys, "argv", [argv0, *orig[2:]])
    monkeypatch.setattr(sys, "orig_argv", orig)
    assert dmarl_jax._run_as_command() is expected

"""Ctrl-C and SIGTERM inside an Interrupts block: KeyboardInterrupt at once,
the exit status of the signal that came, the handlers before restored."""

import os
import signal
import threading
import time

import pytest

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

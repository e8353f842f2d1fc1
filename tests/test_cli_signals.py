"""Interrupts are interrupts: ``tmmoe`` ends a command that saw SIGINT or SIGTERM as interrupted.

A library may catch the ``KeyboardInterrupt`` raised inside it and report it
as something else (pandas' C parser turns it into an OSError about reading
the source, which the reader reports as a CSV it cannot parse) or swallow it.
The command line must say "interrupted" and exit 130 (SIGINT) or 143
(SIGTERM) whatever came back, never a data error and never 0.
"""

from __future__ import annotations

import os
import signal

import pytest

from replication import cli
from replication.errors import InputError

pytestmark = pytest.mark.unit


def _fake(monkeypatch, body):
    """Replace the ``convert-lanes`` command by ``body(args)``."""
    old = cli.COMMANDS["convert-lanes"]
    monkeypatch.setitem(cli.COMMANDS, "convert-lanes", cli.Command(old.configure, body, old.help))


ARGS = ["convert-lanes", "in.npy", "out.csv", "--units", "ft"]


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupt_reported_as_a_data_error_is_an_interrupt(monkeypatch, capsys, sig, code):
    def body(args):
        try:
            os.kill(os.getpid(), sig)
        except KeyboardInterrupt:          # what pandas does inside read_csv
            raise InputError("could not be parsed as CSV (Calling read(nbytes) on source failed)",
                             path="x.csv", hint="check that it is a CitySim CSV") from None
        return 0

    _fake(monkeypatch, body)
    assert cli.main(ARGS) == code
    err = capsys.readouterr().err
    assert err.strip() == "interrupted; finished outputs are kept, rerun to resume"


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_swallowed_interrupt_never_exits_0(monkeypatch, capsys, sig, code):
    def body(args):
        try:
            os.kill(os.getpid(), sig)
        except KeyboardInterrupt:
            pass
        return 0

    _fake(monkeypatch, body)
    assert cli.main(ARGS) == code
    assert "interrupted" in capsys.readouterr().err


def test_an_interrupt_that_propagates_and_the_handlers_are_restored(monkeypatch, capsys):
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)

    def body(args):
        os.kill(os.getpid(), signal.SIGTERM)
        return 0

    _fake(monkeypatch, body)
    assert cli.main(ARGS) == 143
    assert "interrupted" in capsys.readouterr().err
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before


def test_without_a_signal_errors_and_successes_are_unchanged(monkeypatch, capsys):
    _fake(monkeypatch, lambda args: (_ for _ in ()).throw(InputError("bad", path="f.csv", hint="fix it")))
    assert cli.main(ARGS) == 2
    assert capsys.readouterr().err.strip() == "error: f.csv: bad. fix it"
    _fake(monkeypatch, lambda args: 0)
    assert cli.main(ARGS) == 0

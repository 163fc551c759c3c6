"""Starting a child that Ctrl-C (SIGINT) can interrupt, whatever the test runner's signal setup.

A shell without job control starts its background commands with SIGINT ignored, and a child
inherits that: Python then installs no KeyboardInterrupt handler, and a Ctrl-C test would fail
for a reason that is not the code's. The child here starts with SIGINT at its default.
"""

from __future__ import annotations

import signal
import subprocess


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def interruptible_popen(cmd: list[str], **kwargs) -> subprocess.Popen:
    """`subprocess.Popen(cmd, **kwargs)` whose child starts with SIGINT at its default action."""
    return subprocess.Popen(cmd, preexec_fn=_default_sigint, **kwargs)


def interrupt_training_at(monkeypatch, epoch_call: int):
    """Make the trainer's `epoch_call`-th epoch (counted from 1, in this process) raise
    KeyboardInterrupt, as a Ctrl-C there would; returns a function that restores the trainer."""
    from ssm_imitation.train import trainer

    real, calls = trainer._train_epoch, []

    def interrupted(*args):
        calls.append(1)
        if len(calls) == epoch_call:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(trainer, "_train_epoch", interrupted)
    return lambda: monkeypatch.setattr(trainer, "_train_epoch", real)

"""The project's user-facing error types (shown as one line, no traceback, by the apps), and
SIGTERM as an interrupt."""

import signal


class ConfigError(ValueError):
    """A config that cannot run; the message names the problem and the way out."""


class Terminated(KeyboardInterrupt):
    """SIGTERM (`kill PID`, a batch system's stop), raised in the main thread as Ctrl-C raises
    KeyboardInterrupt (`interrupt_on_sigterm`): the same clean stop, finished work kept;
    the apps exit with 128 + 15."""

    exit_code = 128 + signal.SIGTERM


def interrupt_on_sigterm() -> None:
    """From now on SIGTERM raises `Terminated` in the main thread (where Ctrl-C would raise)."""
    def handler(signum, frame):
        raise Terminated

    signal.signal(signal.SIGTERM, handler)

"""The project's user-facing error types (shown as one line, no traceback, by the apps)."""


class ConfigError(ValueError):
    """A config that cannot run; the message names the problem and the way out."""

"""Errors the CLI turns into a one-line message and exit code 2."""


class ConfigError(ValueError):
    """A bad option value; its message is one line that names the value and what is allowed."""

"""The one error type an executable turns into ``[<executable>] error: ...`` and exit 2."""


class ConfigurationError(RuntimeError):
    """A node cannot start with the parameters it was given (the message says why)."""

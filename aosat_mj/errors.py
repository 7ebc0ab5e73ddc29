"""Errors that the command line turns into a one-line message and exit code 2."""


class ConfigError(ValueError):
    """Bad input: a configuration value, a model file or a packing that cannot work.

    The message names the field, the value and what is allowed, on one line.
    """


class SimulationError(RuntimeError):
    """A run went unstable (MuJoCo warning or NaN); the message names the time."""


class UserCodeError(SimulationError):
    """A user's law or controller misbehaved in flight; the message names the time, mode and law."""


def require(ok: bool, field_name: str, value: object, allowed: str) -> None:
    """Raise ConfigError "FIELD = VALUE is not allowed: expected ALLOWED" unless ``ok``."""
    if not ok:
        raise ConfigError(f"{field_name} = {value!r} is not allowed: expected {allowed}")


def one_line(error: BaseException | str) -> str:
    """An exception's message (or a text) on one line: white space folded, never empty."""
    text = " ".join(str(error).split())
    return text or (type(error).__name__ if isinstance(error, BaseException) else "")

"""Errors that the command line turns into a one-line message and exit code 2."""


class ConfigError(ValueError):
    """Bad input: a configuration value, a model file or a packing that cannot work.

    The message names the field, the value and what is allowed, on one line.
    """


class SimulationError(RuntimeError):
    """A run went unstable (MuJoCo warning or NaN); the message names the time."""


class RunOverBudget(BaseException):
    """A run went past its wall-clock budget (``aosat-mj batch --run-timeout``).

    Not an Exception, so that no ``except Exception`` on the way, the user's included,
    can swallow it."""


class UserCodeError(SimulationError):
    """A user's law or controller misbehaved in flight; the message names the time, mode and law."""


def require(ok: bool, field_name: str, value: object, allowed: str) -> None:
    """Raise ConfigError "FIELD = VALUE is not allowed: expected ALLOWED" unless ``ok``."""
    if not ok:
        raise ConfigError(f"{field_name} = {shown(value)} is not allowed: expected {allowed}")


def shown(value: object) -> str:
    """A value as the user wrote it in TOML where Python would print it otherwise.

    Numbers, strings and lists read as Python's repr, which TOML shares (but for the
    quotes); dates and times in ISO 8601, booleans as true and false, tables inline.
    """
    import datetime

    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (datetime.date, datetime.time)):  # datetime is a date
        return value.isoformat()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(shown(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {shown(v)}" for k, v in value.items()) + "}"
    return repr(value)


def one_line(error: BaseException | str) -> str:
    """An exception's message (or a text) on one line: white space folded, never empty."""
    text = " ".join(str(error).split())
    return text or (type(error).__name__ if isinstance(error, BaseException) else "")

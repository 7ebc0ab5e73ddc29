"""Finding and reading the project's TOML files (scenarios, sweeps), with one-line errors."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from aosat_mj.errors import ConfigError


def find_toml(ref: str | os.PathLike, what: str, folder: Path) -> Path:
    """The file ``ref`` names: a ``.toml`` path, or the name of a shipped file in ``folder``.

    ``what`` names the kind of file in the error ("scenario", "sweep"), which
    lists the shipped names when ``ref`` is neither.
    """
    path = Path(ref)
    if path.suffix != ".toml":
        path = folder / f"{ref}.toml"
        if not path.is_file():
            shipped = ", ".join(sorted(p.stem for p in folder.glob("*.toml")))
            raise ConfigError(f"{what} = {str(ref)!r} is not allowed: expected one of {shipped} "
                              "or a .toml file")
    elif not path.is_file():
        raise ConfigError(f"{what} = {str(ref)!r} is not allowed: expected an existing .toml file")
    return path


def read_toml(path: str | os.PathLike, what: str) -> dict:
    """The parsed TOML file ``path``; ConfigError "WHAT file PATH ..." (one line) if it cannot be.

    A missing or unreadable file, text that is not UTF-8, and invalid TOML are
    each one line naming the file.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} file {str(path)!r} cannot be read: not UTF-8 text ({exc.reason} "
                          f"at byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(f"{what} file {str(path)!r} cannot be read: {exc.strerror or exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} file {str(path)!r} is not valid TOML: {' '.join(str(exc).split())}") from None

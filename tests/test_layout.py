"""docs/layout.md is the map of the code: every module of both packages is named in it.

A top-level module counts as named when its file name starts an entry of the map or is
named in one (``health.py``); a module in a folder, when its file name is named in that
folder's entry (``rigid.py`` in the entry that starts ``physics/``, with its continuation
lines). Packages' ``__init__.py`` files are left out: the folder's entry speaks for them.
"""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("aosat_mj", "controllers")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _entry(lines: list[str], start: str) -> str | None:
    """The map's entry that starts with ``start`` (a folder, ``physics/``), with its continuation."""
    for i, line in enumerate(lines):
        if line.strip().startswith(start):
            depth = _indent(line)
            block = [line]
            for more in lines[i + 1:]:
                if more.strip() and _indent(more) <= depth:
                    break
                block.append(more)
            return "\n".join(block)
    return None


def _named(relative: Path, text: str, lines: list[str]) -> bool:
    name = re.escape(relative.name)
    if len(relative.parts) == 1:
        return re.search(rf"(?<![\w/.]){name}", text) is not None
    folder = _entry(lines, "/".join(relative.parts[:-1]) + "/")
    return folder is not None and re.search(rf"(?<![\w.]){name}", folder) is not None


def _missing() -> list[str]:
    text = (ROOT / "docs" / "layout.md").read_text()
    lines = text.splitlines()
    return [f"{package}/{path.relative_to(ROOT / package)}"
            for package in PACKAGES for path in sorted((ROOT / package).rglob("*.py"))
            if path.name != "__init__.py" and not _named(path.relative_to(ROOT / package), text, lines)]


def test_every_module_is_on_the_map():
    missing = _missing()
    assert not missing, "modules missing from docs/layout.md: " + ", ".join(missing)

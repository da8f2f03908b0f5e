"""Set `key = value` lines in a TOML text, keeping its comments, order and layout: how the tools that write config
files (identify --write-device, tune robust --write, an envelope drop's config tree) change the few values they
own. tomllib reads TOML but does not write it, and a rewrite through a TOML writer would lose every comment, which
in config/ carry the sources and the reasons; callers load the result back to check it."""
from __future__ import annotations

import re

_HEADER = re.compile(r"^\s*\[\s*([^\]]+?)\s*\]\s*(#.*)?$")
_KEY = re.compile(r"^\s*([A-Za-z0-9_-]+)\s*=")


def set_keys(text: str, section: str | None, values: dict[str, str], add: bool = True) -> str:
    """text with each `key = value` of `values` (value: a TOML literal, as written) set in the table [section]
    (None: the top-level table, before the first header). A key already there has its line replaced; a missing
    key is added first in the table, the table appended when it is missing (add=False: a missing key or table is
    left out instead). One-line `key = value` entries only: arrays of tables and multi-line values are not edited."""
    lines = text.splitlines()
    start = -1  # the line before the table's first: its header, or -1 for the top-level table
    if section is not None:
        found = next((i for i, line in enumerate(lines) if _header(line) == section), None)
        if found is None:
            if not add:
                return text
            lines += ["", f"[{section}]"]
            found = len(lines) - 1
        start = found
    end = next((i for i in range(start + 1, len(lines)) if lines[i].lstrip().startswith("[")), len(lines))
    missing = dict(values)
    for i in range(start + 1, end):
        match = _KEY.match(lines[i])
        if match and match.group(1) in missing:
            lines[i] = f"{match.group(1)} = {missing.pop(match.group(1))}"
    if add:
        where = start + 1 if section is not None else end
        lines[where:where] = [f"{k} = {v}" for k, v in missing.items()]
    return "\n".join(lines) + "\n"


def _header(line: str) -> str | None:
    """The table name of a `[name]` header line, else None (`[[array]]` headers are not tables)."""
    if line.lstrip().startswith("[["):
        return None
    match = _HEADER.match(line)
    return match.group(1) if match else None

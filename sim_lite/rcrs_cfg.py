"""Reading the `key: value` files of an RCRS map's `config/` folder — the one reader sim_lite and tools use."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path


def read_cfg(path: str | Path) -> dict[str, str]:
    """The `key: value` (or `key = value`) lines of one RCRS config file; a missing file gives {}.

    Comments (`#` to the end of the line) and directives (`!include …`, not followed) are skipped; a key set
    twice keeps its last value, as the kernel's loader does. Append lines (`key +: value`) are not values
    of `key` and are skipped too.
    """
    out: dict[str, str] = {}
    path = Path(path)
    if not path.is_file():
        return out
    for raw in path.read_text(encoding="utf-8", errors="replace").splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line or line.startswith("!"):
            continue
        cut = min((i for i in (line.find(":"), line.find("=")) if i >= 0), default=-1)
        if cut <= 0:
            continue
        key = line[:cut].strip()
        if key.endswith("+"):
            continue
        out[key] = line[cut + 1 :].strip()
    return out


def read_cfgs(paths: Iterable[str | Path]) -> dict[str, str]:
    """Several config files merged in order (a later file's value wins)."""
    out: dict[str, str] = {}
    for p in paths:
        out.update(read_cfg(p))
    return out

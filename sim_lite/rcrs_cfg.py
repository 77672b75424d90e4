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
    return _read(Path(path), follow=False, seen=frozenset())


def read_cfg_included(path: str | Path) -> dict[str, str]:
    """`read_cfg`, with each `!include FILE` line (relative to the including file's folder) read where it
    stands, as the kernel's loader does; a file that includes itself on one chain is read once."""
    return _read(Path(path), follow=True, seen=frozenset())


def _read(path: Path, follow: bool, seen: frozenset[Path]) -> dict[str, str]:
    out: dict[str, str] = {}
    if not path.is_file() or path.resolve() in seen:
        return out
    seen = seen | {path.resolve()}
    for raw in path.read_text(encoding="utf-8", errors="replace").splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith("!"):
            if follow and line.startswith("!include"):
                out.update(_read(path.parent / line[len("!include"):].strip(), True, seen))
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

"""On-disk cache of per-map precomputations (the fire model's rays and cell coverage).

Entries are `.npz` files named by a key (a hex digest the caller derives from real geometry and parameters),
stored in `$FIREBRIGADE_CACHE` or `~/.cache/firebrigade`. Files are written atomically (temp file + rename),
and each stores its own key, so a truncated, corrupt or mismatched file is detected on load, logged, and
treated as a miss (the caller rebuilds and overwrites it).
"""

from __future__ import annotations

import logging
import os
import zipfile
from pathlib import Path

import numpy as np

from agent.atomic import atomic_path

log = logging.getLogger(__name__)

_KEY_FIELD = "__cache_key__"
MAX_ENTRIES = 2000  # per kind; beyond this the least recently written entries are removed


def cache_dir() -> Path:
    """The user cache directory (not created here)."""
    env = os.environ.get("FIREBRIGADE_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "firebrigade"


def cache_path(kind: str, key: str, directory: Path | None = None) -> Path:
    return (directory or cache_dir()) / f"{kind}-{key}.npz"


def load(
    kind: str, key: str, required: tuple[str, ...], directory: Path | None = None
) -> dict[str, np.ndarray] | None:
    """The arrays of a cache entry, or None on a miss. A damaged entry logs a warning and counts as a miss."""
    path = cache_path(kind, key, directory)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}  # reading checks every member's CRC
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        log.warning("cache file %s is corrupt (%s); rebuilding it", path, exc)
        return None
    stored = arrays.pop(_KEY_FIELD, None)
    if stored is None or str(stored) != key:
        log.warning("cache file %s does not hold key %s; rebuilding it", path, key)
        return None
    missing = [name for name in required if name not in arrays]
    if missing:
        log.warning("cache file %s lacks %s; rebuilding it", path, ", ".join(missing))
        return None
    return arrays


def store(kind: str, key: str, arrays: dict[str, np.ndarray], directory: Path | None = None) -> Path | None:
    """Write an entry atomically. A cache that cannot be written is only a warning (the run goes on)."""
    path = cache_path(kind, key, directory)
    try:
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **arrays, **{_KEY_FIELD: np.array(key)})
        _prune(path.parent, kind)
        return path
    except OSError as exc:
        log.warning("cannot write cache file %s (%s)", path, exc)
        return None


def _prune(directory: Path, kind: str, keep: int | None = None) -> None:
    """Remove the oldest entries of `kind` beyond `keep` (procedural cities would otherwise pile up)."""
    keep = MAX_ENTRIES if keep is None else keep
    entries = list(directory.glob(f"{kind}-*.npz"))
    if len(entries) <= keep:
        return

    def age(p: Path) -> float:
        try:
            return p.stat().st_mtime
        except OSError:
            return 0.0

    for old in sorted(entries, key=age)[: len(entries) - keep]:
        try:
            old.unlink()
        except OSError:
            pass

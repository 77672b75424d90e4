"""A checkpoint journal for long commands (`evaluate`, `experiment`): never lose the finished part of a run.

One JSON Lines file: the first line holds the run's settings, every further line one finished unit (an
evaluation case, an experiment seed) as ``{"key": ..., "value": ...}``, appended and flushed to disk as soon
as the unit is done. It is created with the first finished unit (a run that fails at once leaves nothing),
named in the interrupt message, and removed when the run completes and its output is written. `--resume`
reads it back; a journal of other settings is refused with the settings that differ, and a line torn by a
crash (the last one) is dropped.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


class JournalError(Exception):
    """A journal that cannot be resumed: missing, damaged, or written with other settings."""


class Journal:
    def __init__(self, path: Path, settings: dict[str, Any]) -> None:
        self.path = Path(path)
        self.settings = json.loads(json.dumps(settings))  # the form it is stored and compared in
        self.units: dict[str, Any] = {}
        self._fh = None

    @classmethod
    def resume(cls, path: Path, settings: dict[str, Any]) -> Journal:
        """The journal at `path`, whose settings must equal `settings`; its finished units in `units`."""
        j = cls(path, settings)
        if not j.path.is_file():
            raise JournalError(f"no checkpoint {j.path} to resume (a run writes it when its first unit is done)")
        try:
            lines = j.path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            raise JournalError(f"cannot read checkpoint {j.path} ({exc})") from None
        try:
            head = json.loads(lines[0]) if lines else None
        except json.JSONDecodeError:
            head = None
        if not isinstance(head, dict) or "settings" not in head:
            raise JournalError(f"{j.path}: not a firebrigade checkpoint journal")
        diffs = [k for k in sorted(set(head["settings"]) | set(j.settings))
                 if head["settings"].get(k) != j.settings.get(k)]
        if diffs:
            what = "; ".join(f"{k}: checkpoint {head['settings'].get(k)!r}, now {j.settings.get(k)!r}" for k in diffs)
            raise JournalError(f"{j.path} was made with other settings ({what}); give the same options to resume, "
                               "or start afresh without --resume")
        for line in lines[1:]:
            try:
                entry = json.loads(line)
                j.units[str(entry["key"])] = entry["value"]
            except (json.JSONDecodeError, KeyError, TypeError):
                break  # a line torn by a crash: everything before it is whole
        j._rewrite()  # drop a torn tail so appends start on a fresh line
        return j

    def add(self, key: str, value: Any) -> None:
        """Record one finished unit, durably (flushed and fsynced before returning)."""
        self.units[str(key)] = value
        if self._fh is None:
            self._rewrite()
        self._fh.write(json.dumps({"key": str(key), "value": value}, allow_nan=False) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def _rewrite(self) -> None:
        from agent.atomic import atomic_write

        text = json.dumps({"settings": self.settings}) + "\n"
        text += "".join(json.dumps({"key": k, "value": v}, allow_nan=False) + "\n" for k, v in self.units.items())
        atomic_write(self.path, text)
        self._fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - kept open for appends, closed in close()

    @property
    def exists(self) -> bool:
        return self._fh is not None

    def interrupted(self, finished: str, none: str) -> str:
        """Close the journal kept for a resume and say what it holds: `finished` names the finished units
        (it reads on with "... in PATH"), `none` is said when nothing had finished."""
        self.close(complete=False)
        if not self.units:
            return none
        return f"{finished} in {self.path}; continue with the same options and --resume"

    def close(self, *, complete: bool) -> None:
        """Close; a complete run removes its journal (its output is written)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        if complete:
            self.path.unlink(missing_ok=True)


__all__ = ["Journal", "JournalError"]

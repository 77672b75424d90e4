"""Where the data lives: the one resolver for "map NAME" and "the recorded traces".

The package ships what its defaults and tests need (`sim_lite/data/maps/`: test, sakae, sakae-fire-era;
`protocol/data/traces/`: the recorded kernel traces; each folder's README says where the files come from), so
an installed package works with nothing beside it. Other places may add maps, in this order after the
shipped ones: an rcrs-server checkout (`--rcrs-home`, else `$RCRS_HOME`: its `maps/NAME`),
`$FIREBRIGADE_SHARED/maps` and `../shared/maps` beside a source checkout (development data).

A `--map` value that names an existing directory is that directory; anything else is a map name.
"""

from __future__ import annotations

import os
from pathlib import Path

from sim_lite.gml import GML_NAMES


class DataNotFoundError(LookupError):
    """A map name or data folder found nowhere; the message names what was looked for and where."""


def shipped_maps_dir() -> Path:
    """The folder of the maps the package ships (one subfolder per map)."""
    import sim_lite

    return Path(sim_lite.__file__).resolve().parent / "data" / "maps"


def traces_dir() -> Path:
    """The recorded kernel traces the package ships (`protocol/data/traces`)."""
    import protocol

    return Path(protocol.__file__).resolve().parent / "data" / "traces"


def team_trace_dir() -> Path:
    """A recorded team of 12 brigades on Sakae fire-era (`protocol/data/traces/sakae-team`), for `bench agent`."""
    return traces_dir() / "sakae-team"


def shared_dir() -> Path | None:
    """Development data: `$FIREBRIGADE_SHARED`, else `../shared` beside a source checkout; None if absent."""
    env = os.environ.get("FIREBRIGADE_SHARED")
    path = Path(env) if env else Path(__file__).resolve().parent.parent.parent / "shared"
    return path if path.is_dir() else None


def map_roots(rcrs_home: str | os.PathLike[str] | None = None) -> list[Path]:
    """Folders holding maps as subfolders, in the order a name is looked up."""
    roots = [shipped_maps_dir()]
    home = rcrs_home if rcrs_home is not None else os.environ.get("RCRS_HOME")
    if home:
        roots.append(Path(home) / "maps")
    shared = shared_dir()
    if shared is not None:
        roots.append(shared / "maps")
    return roots


def is_map_dir(path: Path) -> bool:
    """An RCRS map directory (map/map.gml[.xz]) or its map/ folder."""
    return any((folder / name).is_file() for folder in (path, path / "map") for name in GML_NAMES)


def known_maps(rcrs_home: str | os.PathLike[str] | None = None) -> list[str]:
    names: list[str] = []
    for root in map_roots(rcrs_home):
        if root.is_dir():
            names += [p.name for p in sorted(root.iterdir()) if p.is_dir() and is_map_dir(p) and p.name not in names]
    return names


def find_map(map_arg: str | os.PathLike[str], rcrs_home: str | os.PathLike[str] | None = None) -> Path:
    """The map directory `map_arg` names: an existing directory as given, else the first map of that name in
    `map_roots`. DataNotFoundError (one line: what, where looked, which names exist) otherwise."""
    path = Path(map_arg)
    if path.is_dir():
        if not is_map_dir(path):
            raise DataNotFoundError(f"{path}: not an RCRS map directory (no map/map.gml)")
        return path
    name = str(map_arg)
    if os.sep not in name and "/" not in name:
        for root in map_roots(rcrs_home):
            cand = root / name
            if cand.is_dir() and is_map_dir(cand):
                return cand
    known = ", ".join(known_maps(rcrs_home)) or "none"
    raise DataNotFoundError(f"map {name!r}: not a map directory nor a known map name (known: {known})")


def map_fires(scenario: Path) -> tuple[int, ...]:
    """The initial fires a scenario.xml lists (empty if it lists none or cannot be read)."""
    from tools.kernel.errors import ScenarioError
    from tools.kernel.scenario import read_scenario

    try:
        return tuple(read_scenario(Path(scenario)).fires)
    except (ScenarioError, OSError):
        return ()


def fire_scenario(map_dir: Path) -> Path | None:
    """A scenario with fire for a map: its own scenario.xml if that lists fires, else our shipped fire scenario
    for a map of that name (`tools.kernel.scenarios`: test, sakae), else None."""
    from sim_lite.gml import MapError, resolve_map_files
    from tools.kernel.scenarios import shipped_path

    try:
        _, own = resolve_map_files(map_dir)
    except MapError:
        return None
    if own.is_file() and map_fires(own):
        return own
    shipped = shipped_path(Path(map_dir).name)
    if shipped is not None and shipped.is_file():
        return Path(str(shipped))
    return None


def unpack_gml(packed: Path, out: Path) -> Path:
    """Write the plain `map.gml` of a shipped `map.gml.xz` to `out` (the kernel's GIS reads plain GML only)."""
    import lzma
    import shutil

    with lzma.open(packed) as src, open(out, "wb") as dst:
        shutil.copyfileobj(src, dst)
    return out


def export_map(map_dir: Path, dest: Path) -> Path:
    """Copy a map directory to `dest` the way an rcrs-server checkout holds it (map/map.gml uncompressed), so
    the real kernel and tools that expect plain files can read a shipped map. Returns `dest`."""
    import shutil

    shutil.copytree(map_dir, dest, dirs_exist_ok=True)
    for packed in dest.rglob("map.gml.xz"):
        unpack_gml(packed, packed.with_suffix(""))
        packed.unlink()
    return dest


__all__ = ["export_map", "unpack_gml", "fire_scenario", "map_fires", "DataNotFoundError", "find_map", "known_maps", "map_roots", "shared_dir", "shipped_maps_dir",
           "traces_dir"]

"""The rcrs-server checkout a run uses: is it built, is Java there, where are a map's files."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from sim_lite.gml import GML_NAMES
from tools.kernel.errors import JavaError, MapFilesError, NotABuiltCheckoutError

MIN_JAVA = 17  # rcrs-server 2.x is built for Java 17 (build.gradle sourceCompatibility)

# Jars the checkout's own build writes to jars/, one per module.
REQUIRED_JARS = ("kernel", "rescuecore2", "standard", "gis2", "maps", "misc", "traffic3", "resq-fire",
                 "ignition", "collapse", "clear", "sample")

# Config files a run reads from the map's config/ directory.
REQUIRED_CONFIG = ("kernel.cfg", "common.cfg", "misc.cfg", "traffic3.cfg", "resq-fire.cfg", "ignition.cfg",
                   "collapse.cfg", "clear.cfg", "civilian.cfg", "gis.cfg")


@dataclass(frozen=True)
class Checkout:
    home: Path

    @property
    def jars(self) -> Path:
        return self.home / "jars"

    @property
    def lib(self) -> Path:
        return self.home / "lib"

    def classpath(self) -> str:
        # Java expands "dir/*" to every jar in dir.
        return f"{self.jars}/*{os.pathsep}{self.lib}/*"


def open_checkout(home: str | os.PathLike[str]) -> Checkout:
    """Check that `home` is an rcrs-server checkout built with its own tooling."""
    path = Path(home).expanduser().resolve()
    if not path.is_dir():
        raise NotABuiltCheckoutError(f"RCRS_HOME {path} is not a directory")
    if not (path / "modules" / "kernel").is_dir() and not (path / "jars").is_dir():
        raise NotABuiltCheckoutError(f"RCRS_HOME {path} is not an rcrs-server checkout (no modules/kernel, no jars/)")
    missing = [f"jars/{j}.jar" for j in REQUIRED_JARS if not (path / "jars" / f"{j}.jar").is_file()]
    if not (path / "lib").is_dir() or not any((path / "lib").glob("*.jar")):
        missing.append("lib/*.jar")
    if missing:
        raise NotABuiltCheckoutError(
            f"RCRS_HOME {path} is not a built rcrs-server checkout: missing {', '.join(missing)} "
            "(build it with its own tooling, as its README describes)")
    return Checkout(path)


def find_java() -> str:
    """Path of the java executable (JAVA_HOME first, then PATH), checked to be Java >= MIN_JAVA."""
    java_home = os.environ.get("JAVA_HOME")
    candidate = str(Path(java_home) / "bin" / "java") if java_home else None
    if not candidate or not os.access(candidate, os.X_OK):
        candidate = shutil.which("java")
    if not candidate:
        raise JavaError(f"java not found (set JAVA_HOME or put Java {MIN_JAVA}+ on PATH)")
    try:
        proc = subprocess.run([candidate, "-version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise JavaError(f"could not run {candidate} -version: {exc}") from None
    major = java_major_version(proc.stderr + proc.stdout)
    if major is None:
        raise JavaError(f"could not read the version of {candidate}: {proc.stderr.strip()[:200]!r}")
    if major < MIN_JAVA:
        raise JavaError(f"{candidate} is Java {major}; rcrs-server needs Java {MIN_JAVA} or newer")
    return candidate


def java_major_version(version_text: str) -> int | None:
    """Major version from `java -version` output: '1.8.0_392' -> 8, '17.0.15' -> 17, '21' -> 21."""
    m = re.search(r'version "(\d+)(?:\.(\d+))?', version_text)
    if not m:
        return None
    first = int(m.group(1))
    return int(m.group(2) or 0) if first == 1 else first


@dataclass(frozen=True)
class MapSource:
    """A map directory laid out as rcrs-server's maps/<name>: map/map.gml, map/scenario.xml, config/*.cfg."""

    name: str
    root: Path

    @property
    def gml(self) -> Path:
        """map/map.gml, or the xz-compressed map/map.gml.xz the package ships (the launcher unpacks it)."""
        plain = self.root / "map" / "map.gml"
        packed = self.root / "map" / "map.gml.xz"
        return packed if not plain.is_file() and packed.is_file() else plain

    @property
    def scenario(self) -> Path:
        return self.root / "map" / "scenario.xml"

    @property
    def config(self) -> Path:
        return self.root / "config"


def resolve_map(map_arg: str | os.PathLike[str], checkout: Checkout | None) -> MapSource:
    """`map_arg` is a map directory, or the name of one under the checkout's maps/ or of a map the package
    ships (`tools.datapaths.shipped_maps_dir`: test, sakae, sakae-fire-era), looked up in that order."""
    from tools.datapaths import shipped_maps_dir

    path = Path(map_arg).expanduser()
    if not path.is_dir():
        if checkout is None or os.sep in str(map_arg):
            raise MapFilesError(f"map directory not found: {path}")
        roots = [checkout.home / "maps", shipped_maps_dir()]
        found = [root / str(map_arg) for root in roots if (root / str(map_arg)).is_dir()]
        if not found:
            known = sorted({p.parent.parent.name for root in roots for name in GML_NAMES
                            for p in root.glob(f"*/map/{name}")})
            raise MapFilesError(f"no map named {map_arg!r} in {roots[0]} or among the shipped maps"
                                + (f" (have: {', '.join(known)})" if known else ""))
        path = found[0]
    path = path.resolve()
    if (path.name == "map" and any((path / name).is_file() for name in GML_NAMES)
            and (path.parent / "config").is_dir()):
        path = path.parent  # the map/ folder itself was given
    source = MapSource(path.name, path)
    missing = [str(p.relative_to(path)) for p in (source.gml,) if not p.is_file()]
    missing += [f"config/{c}" for c in REQUIRED_CONFIG if not (source.config / c).is_file()]
    if missing:
        raise MapFilesError(f"map {path} lacks {', '.join(missing)} (expected the layout of rcrs-server's "
                            "maps/<name>: map/map.gml or map/map.gml.xz, and config/*.cfg)")
    return source


@dataclass(frozen=True)
class NodeHomes:
    """Where the rcrs-server checkout is on each machine of a parallel run (``--rcrs-home [NODE=]PATH``).

    A node uses the path given for its host name or IP address (``NODE=PATH``), else the plain ``PATH``
    given for every node, else its own ``$RCRS_HOME`` (set where `ray start` runs on that node).
    """

    default: str | None = None
    per_node: tuple[tuple[str, str], ...] = ()

    @staticmethod
    def parse(specs: list[str] | None, fallback: str | None = None) -> NodeHomes:
        default, per_node = fallback, []
        for spec in specs or []:
            node, sep, path = spec.rpartition("=")
            if sep and node:
                per_node.append((node, path))
            else:
                default = spec
        return NodeHomes(default, tuple(per_node))

    def here(self, names: set[str] | None = None) -> Path:
        """This node's checkout path (not yet checked); NotABuiltCheckoutError when none is named."""
        names = names if names is not None else node_names()
        for node, path in self.per_node:
            if node in names:
                return Path(path)
        chosen = self.default or os.environ.get("RCRS_HOME")
        if not chosen:
            raise NotABuiltCheckoutError(
                f"no rcrs-server checkout named for node {sorted(names)[0]}: pass --rcrs-home "
                f"{sorted(names)[0]}=PATH, or --rcrs-home PATH for every node, or set RCRS_HOME there")
        return Path(chosen)

    def check_here(self) -> str:
        """The node's built checkout (resolved path), checked with its Java; a KernelError names the fault."""
        checkout = open_checkout(self.here())
        find_java()
        return str(checkout.home)


NODE_ADDRESS_ENV = "FIREBRIGADE_NODE_ADDRESS"  # set by tools.executor in a Ray worker: the node's address


def node_names() -> set[str]:
    """What `NODE=` may name for this machine: its host names and addresses (Ray's node address too)."""
    import socket

    names = {socket.gethostname(), socket.getfqdn(), os.environ.get(NODE_ADDRESS_ENV, "")}
    try:
        names.add(socket.gethostbyname(socket.gethostname()))
    except OSError:
        pass
    try:
        import ray

        if ray.is_initialized():
            names.add(ray.util.get_node_ip_address())
    except ImportError:
        pass
    return {n for n in names if n}

"""Compile town sources into `.net.xml` + `.sumocfg` with the SUMO binaries of the eclipse-sumo wheel.

Builds are cached by a hash of the sources, the arguments and the SUMO version, and are
byte-identical on rebuild: the only non-deterministic part of netconvert's output, the
"generated on" header comment, is replaced by one naming the source hash.
"""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from sumo_scenarios.towns import Town, TownError, TownSource

BUILD_FORMAT = 1  # bump when the build recipe changes


def sumo_home() -> Path:
    import sumo  # the eclipse-sumo wheel

    return Path(sumo.SUMO_HOME)


def sumo_binary(name: str) -> Path:
    path = sumo_home() / "bin" / name
    if not path.exists():
        raise TownError(f"SUMO binary {name} not found in {path.parent}; is eclipse-sumo installed?")
    return path


def default_cache_dir() -> Path:
    env = os.environ.get("LEGO_DRIVE_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "lego-drive"


def source_hash(src: TownSource) -> str:
    h = hashlib.sha256()
    h.update(f"format={BUILD_FORMAT};tool={src.tool};args={src.args!r};".encode())
    h.update(sumo_version().encode())
    for f in sorted(src.folder.iterdir()):
        if f.is_file():
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def sumo_version() -> str:
    """The eclipse-sumo wheel's version (the `sumo` module's own `__version__` reads the metadata of a
    distribution named "sumo", finds none and says 0.0.0: a SUMO upgrade would not rebuild the cache)."""
    from importlib import metadata

    try:
        return metadata.version("eclipse-sumo")
    except metadata.PackageNotFoundError:
        import sumo

        return getattr(sumo, "__version__", "unknown")


_HEADER = re.compile(r"<!-- generated on .*?-->\n", re.S)


def _normalise_header(xml: str, digest: str, tool: str) -> str:
    stable = f"<!-- built by lego-drive with {tool} (SUMO {sumo_version()}) from sources {digest} -->\n"
    out, n = _HEADER.subn(stable, xml, count=1)
    return out if n else xml


def _sumocfg(net: str, additionals: list[str]) -> str:
    adds = ",".join(additionals)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<configuration>
    <input>
        <net-file value="{net}"/>
        <additional-files value="{adds}"/>
    </input>
    <time>
        <step-length value="0.1"/>
    </time>
</configuration>
"""


def build_town(src: TownSource, cache_dir: Path | None = None, force: bool = False) -> Town:
    """Build (or reuse) a town in the cache and return it."""
    digest = source_hash(src)
    root = (cache_dir or default_cache_dir()) / "towns"
    out_dir = root / f"{src.name}-{digest}"
    net_name = f"{src.name}.net.xml"
    adds = sorted(p.name for p in src.folder.glob("*.add.xml"))
    town = Town(src.name, out_dir / net_name, tuple(out_dir / a for a in adds),
                out_dir / f"{src.name}.sumocfg", src.description, src.style, cyclists=src.cyclists)
    if out_dir.is_dir() and town.net_file.is_file() and not force:
        return town

    def fill(tmp: Path) -> None:
        _run_tool(src, tmp / net_name)
        raw = (tmp / net_name).read_text()
        (tmp / net_name).write_text(_normalise_header(raw, digest, src.tool))
        for a in adds:
            shutil.copyfile(src.folder / a, tmp / a)
        (tmp / town.sumocfg.name).write_text(_sumocfg(net_name, adds))
        _check_landmark_lanes(tmp / net_name, [tmp / a for a in adds])
    build_folder(out_dir, fill, force)
    return town


def build_folder(out_dir: Path, fill, force: bool = False) -> None:
    """Make `out_dir` whole or not at all: `fill(tmp)` writes into a fresh folder beside it, which
    then takes its place (a failed or killed build leaves nothing half-written behind)."""
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}-", dir=out_dir.parent))
    try:
        fill(tmp)
        if force and out_dir.exists():
            shutil.rmtree(out_dir)
        try:
            tmp.rename(out_dir)
        except OSError:  # a concurrent build won the race; its output is identical
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _run_tool(src: TownSource, out: Path) -> None:
    if src.tool == "netgenerate":
        cmd = [str(sumo_binary("netgenerate")), *src.args, "-o", str(out)]
    else:
        files = {"node-files": ".nod.xml", "edge-files": ".edg.xml", "connection-files": ".con.xml",
                 "tllogic-files": ".tll.xml"}
        cmd = [str(sumo_binary("netconvert"))]
        for opt, suffix in files.items():
            found = sorted(src.folder.glob(f"*{suffix}"))
            if found:
                cmd += [f"--{opt}", ",".join(str(f) for f in found)]
        cmd += [*src.args, "-o", str(out)]
    proc = subprocess.run(cmd + ["--no-warnings", "true"], capture_output=True, text=True)
    if proc.returncode != 0 or not out.is_file():
        raise TownError(f"{src.tool} failed for town {src.name!r}:\n{proc.stderr.strip()[-2000:]}")


def _check_landmark_lanes(net: Path, adds: list[Path]) -> None:
    import xml.etree.ElementTree as ET

    lanes = {ln.get("id") for ln in ET.parse(net).getroot().iter("lane")}
    for add in adds:
        for el in ET.parse(add).getroot():
            lane = el.get("lane")
            if lane is not None and lane not in lanes:
                raise TownError(f"{add.name}: {el.tag} {el.get('id')!r} refers to lane {lane!r}, "
                                "which the built net does not have")

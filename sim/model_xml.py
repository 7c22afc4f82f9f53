"""Model XML and asset paths that do not depend on where the packages are installed.

robosuite builds its MJCF with absolute asset paths (`file="/home/me/venv/.../robosuite/models/
assets/robots/panda/meshes/link0.stl"`), so two clones recording the same demo would store
different bytes, hence different content hashes and episode ids. Recordings store each path
under a known package relative to the folder holding the package instead
(`robosuite/models/assets/...`), the form robomimic and LIBERO datasets carry: robosuite's own
`edit_model_xml` (what robomimic calls before `reset_from_xml_string`) re-roots such a path at
the robosuite installed where it is read, and `resolved_xml` does the same here.
"""

from __future__ import annotations

import importlib.util
import os
import re
from collections.abc import Callable, Iterable
from pathlib import Path

__all__ = ["ASSET_PACKAGES", "package_roots", "portable_path", "portable_xml", "resolved_path",
           "resolved_xml"]

# Packages whose files a simulated scene names: robosuite's robots, grippers, arenas and
# objects; LIBERO's scenes and bddl files.
ASSET_PACKAGES: tuple[str, ...] = ("robosuite", "libero")

# The MJCF attributes that hold a file or folder path (MuJoCo's XML reference).
_PATH_ATTRIBUTE = re.compile(r'\b(file|meshdir|texturedir|assetdir)="([^"]*)"')


def _installed_root(package: str) -> str | None:
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        return None
    return os.path.normpath(next(iter(spec.submodule_search_locations)))


def package_roots(packages: Iterable[str] = ASSET_PACKAGES) -> dict[str, str]:
    """package -> the folder it is imported from here (normalised, symlinks kept), if present."""
    roots = {name: _installed_root(name) for name in packages}
    return {name: root for name, root in roots.items() if root is not None}


def portable_path(path: str, roots: dict[str, str] | None = None) -> str:
    """`path` relative to the folder holding its package (`robosuite/models/...`); a path
    outside every known package is returned unchanged (normalised when it is absolute)."""
    roots = package_roots() if roots is None else roots
    if not os.path.isabs(path):
        return path
    normal = os.path.normpath(path)
    for package, root in roots.items():
        for base in {root, os.path.realpath(root)}:
            if normal == base or normal.startswith(base + os.sep):
                rest = os.path.relpath(normal, base)
                return package if rest == "." else f"{package}/{Path(rest).as_posix()}"
    return normal


def resolved_path(path: str, roots: dict[str, str] | None = None) -> str:
    """The inverse of `portable_path`: a `<package>/...` path rooted at the package here."""
    roots = package_roots() if roots is None else roots
    head, _, rest = path.partition("/")
    if os.path.isabs(path) or head not in roots:
        return path
    return os.path.join(roots[head], *rest.split("/")) if rest else roots[head]


def _rewrite(xml: str, change: Callable[[str], str]) -> str:
    return _PATH_ATTRIBUTE.sub(lambda m: f'{m.group(1)}="{change(m.group(2))}"', xml)


def portable_xml(xml: str, roots: dict[str, str] | None = None) -> str:
    """MJCF `xml` with every asset path made `portable_path` (nothing else changes)."""
    roots = package_roots() if roots is None else roots
    return _rewrite(xml, lambda path: portable_path(path, roots))


def resolved_xml(xml: str, roots: dict[str, str] | None = None) -> str:
    """MJCF from `portable_xml` with its paths rooted at the packages installed here, ready
    for `mujoco.MjModel.from_xml_string` or robosuite's `reset_from_xml_string`."""
    roots = package_roots() if roots is None else roots
    return _rewrite(xml, lambda path: resolved_path(path, roots))

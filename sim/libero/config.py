"""Import libero without its first-run prompt and without a download.

`libero.libero` asks interactive questions on first import unless `LIBERO_CONFIG_PATH` names a
folder with a `config.yaml`, and `get_assets_path()` downloads the assets from a hub unless they
lie in its package folder. `import_libero()` writes a ready config into a folder the toolkit owns
(inside the virtual environment, beside the libero it describes), points `LIBERO_CONFIG_PATH` at
it, and checks that the assets are linked (`sim.libero.assets.link_assets`, run by
`scripts/setup.sh`) before libero is imported.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import yaml

from contract import atomic
from sim.errors import SimError

CONFIG_NAME = "config.yaml"
# Overrides the folder the toolkit writes libero's config into.
CONFIG_DIR_ENV = "SCE_LIBERO_CONFIG_DIR"
INSTALL_HINT = "install the LIBERO extra: SCE_EXTRAS=libero scripts/setup.sh (or make setup-libero)"


def libero_available() -> bool:
    """Whether the `libero` package is installed (without importing it)."""
    return importlib.util.find_spec("libero") is not None


def libero_package_root() -> Path:
    """The `libero/libero` package folder (bddl_files, init_files, assets), without importing it."""
    spec = importlib.util.find_spec("libero")
    if spec is None or not spec.submodule_search_locations:
        raise SimError(f"libero is not installed; {INSTALL_HINT}")
    return Path(next(iter(spec.submodule_search_locations))) / "libero"


def default_config_dir() -> Path:
    """`$SCE_LIBERO_CONFIG_DIR`, else `<sys.prefix>/var/sce-toolkit/libero` (per environment)."""
    override = os.environ.get(CONFIG_DIR_ENV)
    if override:
        return Path(override).expanduser()
    return Path(sys.prefix) / "var" / "sce-toolkit" / "libero"


def config_paths(root: Path, datasets: Path | None = None) -> dict[str, str]:
    """The five paths libero's config holds, as its own default config lays them out."""
    return {
        "benchmark_root": str(root),
        "bddl_files": str(root / "bddl_files"),
        "init_states": str(root / "init_files"),
        "datasets": str(datasets if datasets is not None else root.parent / "datasets"),
        "assets": str(root / "assets"),
    }


def write_config(folder: Path, root: Path | None = None) -> Path:
    """Write (or refresh) `folder/config.yaml` for the installed libero; returns its path.

    An existing config whose paths already match is left untouched; a user's own `datasets`
    entry (where the official demos would live) is kept.
    """
    root = root or libero_package_root()
    path = folder / CONFIG_NAME
    existing: dict[str, Any] = {}
    if path.exists():
        existing = dict(yaml.safe_load(path.read_text(encoding="utf-8")) or {})
    datasets = Path(existing["datasets"]) if "datasets" in existing else None
    wanted = config_paths(root, datasets)
    if existing == wanted:
        return path
    folder.mkdir(parents=True, exist_ok=True)
    atomic.write_text(path, yaml.safe_dump(wanted, sort_keys=True))
    return path


def configure_libero() -> Path:
    """Make `import libero.libero` prompt-free; returns the config folder in use.

    A `LIBERO_CONFIG_PATH` that already holds a config.yaml (the user's own) is respected;
    otherwise the toolkit's folder gets a ready config and the variable points at it.
    """
    current = os.environ.get("LIBERO_CONFIG_PATH")
    if current and (Path(current).expanduser() / CONFIG_NAME).exists():
        return Path(current).expanduser()
    folder = Path(current).expanduser() if current else default_config_dir()
    write_config(folder)
    os.environ["LIBERO_CONFIG_PATH"] = str(folder)
    return folder


def import_libero() -> ModuleType:
    """`libero.libero`, imported prompt-free, with its assets in place and EGL rendering chosen.

    Raises SimError with the install command when the extra or its assets are missing.
    """
    if not libero_available():
        raise SimError(f"libero is not installed; {INSTALL_HINT}")
    from sim.libero.assets import check_assets

    check_assets()
    # EGL renders offscreen on the CPU through Mesa; it must be chosen before mujoco loads GL.
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    if "libero.libero" not in sys.modules:
        configure_libero()
    import libero.libero

    return libero.libero

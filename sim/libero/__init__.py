"""LIBERO-Goal and LIBERO-Long: LIBERO's own environments behind the `SimEnv` interface.

Needs the optional extra (`SCE_EXTRAS=libero scripts/setup.sh` or `make setup-libero`). Nothing
here imports libero until an environment is built, so the task lists work without it.
"""

from sim.libero.assets import check_assets, link_assets
from sim.libero.config import configure_libero, import_libero, libero_available
from sim.libero.env import LiberoEnv, load_init_states, make_libero_env
from sim.libero.suites import (
    LIBERO_TASKS,
    SUITES,
    LiberoTaskSpec,
    get_libero_task,
    suite_tasks,
)

__all__ = [
    "LIBERO_TASKS",
    "SUITES",
    "LiberoEnv",
    "LiberoTaskSpec",
    "check_assets",
    "configure_libero",
    "get_libero_task",
    "import_libero",
    "libero_available",
    "link_assets",
    "load_init_states",
    "make_libero_env",
    "setup_libero",
    "suite_tasks",
]


def setup_libero() -> tuple[str, str]:
    """The setup step: link the assets and write libero's config; returns both paths."""
    from sim.libero.config import default_config_dir, write_config

    assets = link_assets()
    config = write_config(default_config_dir())
    return str(assets), str(config)

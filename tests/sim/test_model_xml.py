"""Recordings do not depend on the install path: portable model XML, same bytes from two
installs, and the stored XML still loads."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import pytest
import robosuite

import sim
from annotate.readers import ReadOptions, get_reader
from sim import make_env
from sim.model_xml import portable_path, portable_xml, resolved_path, resolved_xml

# Records one state-only lift demo with the packages found on PYTHONPATH and prints where
# they were imported from.
RECORD = """
import json, sys
from pathlib import Path
import robosuite, sim
from sim.recording import RecordConfig, record_demos
for fmt in sys.argv[2:]:
    record_demos(RecordConfig(tasks=("lift",), demos_per_task=1, fmt=fmt,
                              out=Path(sys.argv[1]) / fmt, cameras=()))
print(json.dumps({"robosuite": robosuite.__file__, "sim": sim.__file__}))
"""
FORMATS = ("hdf5", "mcap")


def _install(root: Path) -> Path:
    """A second install of the packages a recording uses, reached through another folder."""
    site = root / "site-packages"
    site.mkdir(parents=True)
    for module in (robosuite, sim):
        (site / module.__name__).symlink_to(Path(module.__file__).parent, True)
    return site


def _files(out: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()
    }


def test_two_installs_record_the_same_bytes(tmp_path: Path) -> None:
    runs = []
    for name in ("one", "two"):
        site = _install(tmp_path / name / "install")
        env = {**os.environ, "PYTHONPATH": str(site), "OMP_NUM_THREADS": "1"}
        out = tmp_path / name / "demos"
        command = [sys.executable, "-c", RECORD, str(out), *FORMATS]
        process = subprocess.Popen(
            command, cwd=tmp_path / name, env=env, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True,
        )
        runs.append((process, site, out))
    outs = []
    for process, site, out in runs:
        stdout, stderr = process.communicate(timeout=300)
        assert process.returncode == 0, stderr[-2000:]
        where = json.loads(stdout.strip().splitlines()[-1])
        # each run really imported its own install
        assert where["robosuite"].startswith(str(site)) and where["sim"].startswith(str(site))
        outs.append(out)
    first, second = (_files(out) for out in outs)
    assert first.keys() == second.keys() and "hdf5/lift/lift_000.hdf5" in first
    for name, content in first.items():
        assert content == second[name], f"{name} differs between the two installs"
        assert str(tmp_path).encode() not in content, f"{name} names its install path"
    reader = get_reader("hdf5")
    ids = [
        [d.episode_id for d in reader.episodes(out / "hdf5/lift/lift_000.hdf5", ReadOptions())]
        for out in outs
    ]
    assert ids[0] == ids[1] and len(ids[0]) == 1


def test_stored_xml_is_portable_and_loads(tmp_path: Path) -> None:
    with make_env("lift", cameras=()) as env:
        raw = str(env.raw.model.get_xml())
        stored = env.model_xml()
        compiled = env.raw.sim.model._model
        assert 'file="/' in raw  # what robosuite builds: absolute paths
        assert 'file="/' not in stored and 'file="robosuite/' in stored
        assert stored == portable_xml(raw)
        # robosuite's (and robomimic's) own re-rooting reads the stored form
        for xml in (resolved_xml(stored), env.raw.edit_model_xml(stored)):
            model = mujoco.MjModel.from_xml_string(xml)
            assert (model.nq, model.nbody, model.nmesh, model.ntex) == (
                compiled.nq, compiled.nbody, compiled.nmesh, compiled.ntex
            )


def test_paths_outside_the_packages_are_kept(tmp_path: Path) -> None:
    roots = {"robosuite": str(tmp_path / "venv" / "robosuite")}
    inside = str(tmp_path / "venv/robosuite/models/assets/../textures/a.png")
    assert portable_path(inside, roots) == "robosuite/models/textures/a.png"
    assert resolved_path("robosuite/models/textures/a.png", roots) == os.path.join(
        roots["robosuite"], "models", "textures", "a.png"
    )
    assert portable_path("/elsewhere/mesh.stl", roots) == "/elsewhere/mesh.stl"
    assert portable_path("relative/mesh.stl", roots) == "relative/mesh.stl"
    assert resolved_path("other/mesh.stl", roots) == "other/mesh.stl"
    xml = f'<mujoco><asset><mesh name="m" file="{inside}"/></asset></mujoco>'
    assert portable_xml(xml, roots) == (
        '<mujoco><asset><mesh name="m" file="robosuite/models/textures/a.png"/></asset></mujoco>'
    )
    assert resolved_xml(portable_xml(xml, roots), roots) == xml.replace(
        inside, os.path.normpath(inside)
    )


@pytest.mark.parametrize("package", ["robosuite"])
def test_installed_package_paths_round_trip(package: str) -> None:
    root = Path(robosuite.__file__).parent
    path = str(root / "models" / "assets" / "robots" / "panda" / "meshes" / "link0.stl")
    assert portable_path(path) == f"{package}/models/assets/robots/panda/meshes/link0.stl"
    assert resolved_path(portable_path(path)) == path

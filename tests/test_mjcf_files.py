"""The MJCF files in plain MuJoCo, as a user opens them (``mujoco.MjModel.from_xml_path``, the
viewer): from any working directory, by a relative or an absolute path, without a warning or
a ``MUJOCO_LOG.TXT``; the saved composed world reloads to the same model."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

from evgrasp.assets import asset_path
from evgrasp.assets.models import world_model

MODELS = ("scene.xml", "ur5e.xml", "gripper.xml")
UR5E = asset_path("ur5e")
LOAD = "import sys, mujoco\nm = mujoco.MjModel.from_xml_path(sys.argv[1])\nprint(m.nbody, m.nq)\n"


def _logs(*folders: Path) -> list[Path]:
    return [f / "MUJOCO_LOG.TXT" for f in folders if (f / "MUJOCO_LOG.TXT").exists()]


def _load_in(cwd: Path, path: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", LOAD, path], cwd=cwd, capture_output=True,
                          text=True, timeout=120)  # fmt: skip


@pytest.mark.parametrize("name", MODELS)
def test_model_loads_from_any_directory_without_a_warning(name: str, tmp_path: Path) -> None:
    before = _logs(UR5E, UR5E.parent.parent)
    target = UR5E / name
    cases = [
        (tmp_path, os.path.relpath(target, tmp_path)),  # relative, with directory parts
        (tmp_path, str(target)),  # absolute
        (UR5E, name),  # from the asset folder itself
        (UR5E.parent.parent, f"{UR5E.parent.name}/ur5e/{name}"),  # as the README's viewer line
    ]
    sizes = set()
    for cwd, path in cases:
        out = _load_in(cwd, path)
        assert out.returncode == 0, f"{path} from {cwd}: {out.stderr[-1500:]}"
        assert "WARNING" not in out.stdout + out.stderr, out.stdout + out.stderr
        assert out.stderr.strip() == "", out.stderr
        sizes.add(out.stdout.strip())
    assert len(sizes) == 1, sizes  # the same model every way
    assert _logs(tmp_path, UR5E, UR5E.parent.parent) == before


def _names(m: mujoco.MjModel) -> dict[str, list[str]]:
    kinds = {"body": m.nbody, "joint": m.njnt, "geom": m.ngeom, "site": m.nsite,
             "camera": m.ncam, "light": m.nlight, "actuator": m.nu, "material": m.nmat,
             "key": m.nkey, "equality": m.neq, "texture": m.ntex}  # fmt: skip
    return {k: [getattr(m, k)(i).name for i in range(n)] for k, n in kinds.items()}


def _differences(a: mujoco.MjModel, b: mujoco.MjModel) -> list[str]:
    """Fields of two models that differ: integers exactly, reals to the 6 significant digits
    that MuJoCo's XML writer keeps."""
    out = []
    for field in dir(a):
        if field.startswith("_"):
            continue
        try:
            x, y = getattr(a, field), getattr(b, field)
        except Exception:  # a few properties are not plain arrays
            continue
        if isinstance(x, int | float) and not isinstance(x, bool):
            x, y = np.asarray(x), np.asarray(y)
        if not isinstance(x, np.ndarray):
            continue
        if x.shape != y.shape:
            out.append(f"{field}: shape {x.shape} != {y.shape}")
        elif x.dtype.kind == "f":
            if not np.allclose(x, y, rtol=1e-5, atol=1e-6, equal_nan=True):
                out.append(f"{field}: max |diff| {np.nanmax(np.abs(x - y)):.3g}")
        elif not np.array_equal(x, y):
            out.append(field)
    return out


def test_saved_scene_reloads_to_the_same_model(tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # MuJoCo's warnings reach Python as warnings
        model = mujoco.MjModel.from_xml_path(str(UR5E / "scene.xml"))
        saved = tmp_path / "saved_scene.xml"
        mujoco.mj_saveLastXML(str(saved), model)
        again = mujoco.MjModel.from_xml_path(str(saved))
    assert (again.nq, again.nv, again.nu, again.nbody, again.ngeom) == (
        model.nq, model.nv, model.nu, model.nbody, model.ngeom)  # fmt: skip
    assert _names(again) == _names(model)
    np.testing.assert_allclose(again.qpos0, model.qpos0, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(again.key_qpos, model.key_qpos, rtol=1e-5, atol=1e-6)
    assert _differences(model, again) == []
    # One step of physics from home agrees too.
    d1, d2 = mujoco.MjData(model), mujoco.MjData(again)
    for m, d in ((model, d1), (again, d2)):
        mujoco.mj_resetDataKeyframe(m, d, 0)
        mujoco.mj_step(m, d)
    np.testing.assert_allclose(d2.qpos, d1.qpos, atol=1e-5)  # the keyframe written to 6 digits


def test_evgrasp_world_is_the_file_world() -> None:
    """evgrasp's loader composes exactly what plain MuJoCo reads from scene.xml."""
    plain = mujoco.MjModel.from_xml_path(str(UR5E / "scene.xml"))
    assert _names(world_model()) == _names(plain)
    assert _differences(world_model(), plain) == []

"""Start-up hook that registers evgrasp's Gymnasium environments when Gymnasium loads.

Gymnasium >= 1.0 dropped the ``gymnasium.envs`` entry-point plugins, so a plain
``gym.make("evgrasp/TransparentCubeGrasp-v0")`` would need ``import evgrasp`` first. The
installed ``evgrasp-gym.pth`` imports this module at interpreter start-up; it only adds one
finder to ``sys.meta_path`` that, once ``gymnasium.envs`` has been imported, calls
:func:`evgrasp.gym_registration.register_envs` and removes itself. It never lets an error
escape into the importing program.
"""

from __future__ import annotations

import sys
from importlib.abc import MetaPathFinder


def _register() -> None:
    try:
        from evgrasp.gym_registration import register_envs

        register_envs()
    except Exception:  # a broken evgrasp must not break gymnasium
        pass


class _GymnasiumFinder(MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium.envs":
            return None
        sys.meta_path.remove(self)
        for finder in sys.meta_path:
            find = getattr(finder, "find_spec", None)
            spec = find(name, path, target) if find is not None else None
            if spec is not None:
                break
        else:
            return None
        loader = spec.loader
        original = loader.exec_module

        def exec_module(module) -> None:
            original(module)
            _register()

        loader.exec_module = exec_module
        return spec


def install() -> None:
    """Add the finder (or register at once when Gymnasium is already imported)."""
    if "gymnasium.envs" in sys.modules:
        _register()
    elif not any(isinstance(f, _GymnasiumFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _GymnasiumFinder())

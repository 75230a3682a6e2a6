"""Build hook: ship ``evgrasp-gym.pth`` at the root of site-packages (metadata: pyproject.toml).

The ``.pth`` file runs :mod:`evgrasp_gym_plugin` at start-up so that ``gym.make`` finds
evgrasp's environments without ``import evgrasp`` (Gymnasium >= 1.0 has no plugin loading).
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildPyWithPth(build_py):
    def run(self) -> None:
        super().run()
        self.copy_file("evgrasp-gym.pth", str(Path(self.build_lib) / "evgrasp-gym.pth"))


setup(cmdclass={"build_py": BuildPyWithPth})

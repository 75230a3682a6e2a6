"""The architecture: imports go one way, down the layers (README, pyproject's import-linter
contract), checked statically by lint-imports and at run time through ``sys.modules``."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Source folders of the package (pyproject's package-dir): evgrasp.<name> lives in <folder>/.
SUBPACKAGES = {"envs": "envs", "perception": "perception", "controllers": "controllers",
               "assets": "assets"}  # fmt: skip
LAYERS = ["core", "assets", "perception", "controllers", "envs"]
"""Bottom first; perception and controllers are independent of each other."""
ALWAYS = {"evgrasp", "evgrasp.envs", "evgrasp.envs.registration"}
"""Loaded by ``import evgrasp`` itself (Gymnasium registration, no MuJoCo)."""


def _staged_package(tmp: Path) -> Path:
    """The package as installed (evgrasp/ with its mapped subpackages), so that the contract
    can be checked from an editable install too."""
    dst = tmp / "evgrasp"
    shutil.copytree(ROOT / "evgrasp", dst, ignore=shutil.ignore_patterns("__pycache__"))
    for name, folder in SUBPACKAGES.items():
        shutil.copytree(ROOT / folder, dst / name, ignore=shutil.ignore_patterns("__pycache__"))
    return tmp


def _lint_imports(path: Path) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).parent / "lint-imports"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "importlinter.cli"]
    return subprocess.run([*cmd, str(ROOT / "pyproject.toml")], capture_output=True, text=True,
                          cwd=path, env={"PYTHONPATH": str(path), "PATH": "/usr/bin:/bin"},
                          timeout=300)  # fmt: skip


def test_import_contract_holds_and_catches_a_back_edge(tmp_path) -> None:
    pytest.importorskip("importlinter")
    staged = _staged_package(tmp_path)
    ok = _lint_imports(staged)
    assert ok.returncode == 0, ok.stdout[-2000:] + ok.stderr[-2000:]
    assert "2 kept, 0 broken" in ok.stdout
    # A controllers module reaching up into the simulated world must break the contract.
    with open(staged / "evgrasp" / "controllers" / "interfaces.py", "a") as f:
        f.write("\nimport evgrasp.envs.scene  # a back-edge\n")
    bad = _lint_imports(staged)
    assert bad.returncode != 0 and "evgrasp.controllers is not allowed to import" in bad.stdout


def _readme_test_command() -> str:
    """The command between the README's test-command markers (as .ci/run reads it)."""
    text = (ROOT / "README.md").read_text()
    block = text.split("<!-- test-command:begin -->")[1].split("<!-- test-command:end -->")[0]
    return " ".join(line for line in block.splitlines() if line and not line.startswith("```"))


def test_readme_test_command_checks_the_contract_in_any_install(tmp_path) -> None:
    """In an editable install ``evgrasp`` resolves to the checkout's ``evgrasp/`` folder, which
    lacks the mapped subpackages, so ``lint-imports`` on it fails; the README's command leaves
    the contract to this module's staged check, which passes either way (.ci/run runs the
    command in a regular install and this module again in an editable one)."""
    pytest.importorskip("importlinter")
    cmd = _readme_test_command()
    assert cmd.startswith('pip install ".[test]" && ') and 'pytest -m "not slow"' in cmd
    assert "lint-imports" not in cmd  # it would read whichever evgrasp the folder resolves to
    # The checkout as an editable install presents it: the contract cannot be checked on it.
    checkout = _lint_imports(ROOT)
    assert checkout.returncode != 0 and "Missing layer 'evgrasp.envs'" in checkout.stdout
    # The command's pytest run includes the staged check.
    collected = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", "-q", "-m", "not slow",
         "-p", "no:cacheprovider", str(Path(__file__))],
        capture_output=True, text=True, cwd=tmp_path, timeout=120)  # fmt: skip
    assert "test_import_contract_holds_and_catches_a_back_edge" in collected.stdout


def _modules_of(layer: str) -> list[str]:
    import importlib
    import pkgutil

    pkg = f"evgrasp.{layer}"
    mod = importlib.import_module(pkg)
    return [pkg] + [
        m.name for m in pkgutil.walk_packages(mod.__path__, prefix=f"{pkg}.") if not m.ispkg
    ]


@pytest.mark.parametrize("layer", LAYERS)
def test_each_layer_loads_nothing_above_it(layer: str) -> None:
    above = LAYERS[LAYERS.index(layer) + 1 :]
    if layer == "perception":
        above = [x for x in above if x != "controllers"] + ["controllers"]
    forbidden = [f"evgrasp.{x}" for x in above]
    code = (
        "import importlib, json, sys\n"
        f"for name in {_modules_of(layer)!r}:\n"
        "    importlib.import_module(name)\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.startswith('evgrasp'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tempfile.gettempdir(), timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    loaded = set(json.loads(out.stdout.strip().splitlines()[-1])) - ALWAYS
    leaks = sorted(m for m in loaded if any(m == f or m.startswith(f + ".") for f in forbidden))
    app = sorted(m for m in loaded if m.count(".") == 1 and m.split(".")[1] not in LAYERS)
    assert not leaks and not app, f"{layer} loaded {leaks + app}"


def test_help_imports_no_simulator_or_vision_stack() -> None:
    code = (
        "import sys\n"
        "from evgrasp.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "print([m for m in ('mujoco', 'mink', 'cv2', 'scipy', 'h5py') if m in sys.modules],"
        " file=sys.stderr)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tempfile.gettempdir(), timeout=120)  # fmt: skip
    assert out.returncode == 0 and "usage: evgrasp" in out.stdout
    assert out.stderr.strip().splitlines()[-1] == "[]", out.stderr

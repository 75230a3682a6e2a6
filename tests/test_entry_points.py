"""The command's entry points: the ``evgrasp`` script and ``python -m evgrasp`` are one CLI;
``--version`` is one line ending in a newline."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import evgrasp
from evgrasp.cli import main


def _run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=120)


def test_version_is_one_line_with_a_newline(capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    assert out == f"evgrasp {evgrasp.__version__}\n"


def test_python_m_evgrasp_is_the_cli(tmp_path: Path) -> None:
    module = _run([sys.executable, "-m", "evgrasp", "--version"], tmp_path)
    assert module.returncode == 0, module.stderr
    assert module.stdout == f"evgrasp {evgrasp.__version__}\n"
    script = shutil.which("evgrasp", path=str(Path(sys.executable).parent))
    if script is not None:  # the console script of this environment
        assert _run([script, "--version"], tmp_path).stdout == module.stdout
    usage = _run([sys.executable, "-m", "evgrasp", "--help"], tmp_path)
    assert usage.returncode == 0 and usage.stdout.startswith("usage: evgrasp")
    bad = _run([sys.executable, "-m", "evgrasp", "no-such-command"], tmp_path)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr

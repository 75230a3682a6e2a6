"""Each Python snippet of the README runs as a script, as a user would paste it.

The vector-env snippet needs its ``__main__`` guard (spawned workers import the script), and
``evgrasp.datasets`` must be reachable after ``import evgrasp``: both failed as pasted before.
Snippets run in a fresh interpreter, in a folder outside the checkout; the dataset snippet gets
a one-sample dataset in ``data/`` first.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_snippets() -> list[str]:
    text = README.read_text() if README.exists() else ""
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


SNIPPETS = python_snippets()


def test_the_readme_has_its_snippets() -> None:
    if not README.exists():
        pytest.skip("README.md not beside the tests (installed package)")
    assert len(SNIPPETS) >= 3
    vector = [s for s in SNIPPETS if "make_vec" in s]
    assert vector and all('if __name__ == "__main__":' in s for s in vector)


@pytest.mark.parametrize("code", SNIPPETS, ids=[f"snippet{i}" for i in range(len(SNIPPETS))])
def test_readme_snippet_runs_as_a_script(tmp_path, code) -> None:
    if "stable_baselines3" in code:
        pytest.importorskip("stable_baselines3")  # the `rl` extra
    if "evgrasp.datasets.open" in code:
        made = subprocess.run(
            [sys.executable, "-m", "evgrasp.cli", "dataset", "generate", "--out", "data",
             "--samples", "1", "--shard-size", "1", "--duration", "0.2", "--quiet"],
            capture_output=True, text=True, timeout=300, cwd=tmp_path,
        )  # fmt: skip
        assert made.returncode == 0, made.stderr
    script = tmp_path / "snippet.py"
    script.write_text(code)
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr

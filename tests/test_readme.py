"""The README's Python examples run verbatim (against a design folder at artifacts/paper)."""

from __future__ import annotations

import os
import re
import subprocess
import sys

from .conftest import ROOT


def python_blocks() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_has_a_library_example():
    blocks = python_blocks()
    assert blocks and any("load_design" in b for b in blocks)


def test_readme_python_examples_run_verbatim(pipeline, tmp_path):
    # the examples name artifacts/paper: point it at the session's finished design
    (tmp_path / "artifacts").mkdir()
    os.symlink(pipeline, tmp_path / "artifacts" / "paper")
    for i, code in enumerate(python_blocks()):
        res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, f"README python block {i} failed:\n{code}\n{res.stderr}"
        assert "Traceback" not in res.stderr

"""The Python examples of README.md and docs/*.md run verbatim (against a design folder at
artifacts/paper)."""

from __future__ import annotations

import os
import re
import subprocess
import sys

from .conftest import ROOT


DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def python_blocks(path=ROOT / "README.md") -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def test_readme_has_a_library_example():
    blocks = python_blocks()
    assert blocks and any("load_design" in b for b in blocks)


def test_readme_is_short_and_links_into_docs():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    for link in re.findall(r"\]\((docs/[^)#]+)", text):
        assert (ROOT / link).is_file(), link


def test_readme_python_examples_run_verbatim(pipeline, tmp_path):
    # the examples name artifacts/paper: point it at the session's finished design
    (tmp_path / "artifacts").mkdir()
    os.symlink(pipeline, tmp_path / "artifacts" / "paper")
    blocks = [(doc.relative_to(ROOT), i, code) for doc in DOCUMENTS for i, code in enumerate(python_blocks(doc))]
    assert blocks
    for doc, i, code in blocks:
        res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, f"{doc} python block {i} failed:\n{code}\n{res.stderr}"
        assert "Traceback" not in res.stderr

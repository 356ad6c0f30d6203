"""The README's Python examples run as written (from a folder holding the bundled sample_data)."""

import re
import subprocess
import sys

import pytest
from conftest import ROOT, SAMPLE_DATA

BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)


def test_readme_has_python_examples():
    assert len(BLOCKS) >= 2


@pytest.mark.parametrize("code", BLOCKS, ids=[f"block{k}" for k in range(len(BLOCKS))])
def test_readme_example_runs(tmp_path, code):
    (tmp_path / "sample_data").symlink_to(SAMPLE_DATA)
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr

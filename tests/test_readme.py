"""The README's API tour runs as written: every ```python block is executed, in order, in one
namespace, from the repository root (so ../shared/data paths resolve)."""

import os
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_has_an_api_tour():
    assert len(python_blocks(README.read_text())) >= 1


def test_readme_code_blocks_run(tmp_path):
    namespace: dict = {}
    cwd = os.getcwd()
    os.chdir(README.parent)
    try:
        for i, block in enumerate(python_blocks(README.read_text())):
            code = compile(block, f"README.md block {i}", "exec")
            exec(code, namespace)  # noqa: S102 - the point of the test
    finally:
        os.chdir(cwd)

"""The README's Python examples run as written."""

import pathlib
import re

README = pathlib.Path(__file__).resolve().parents[2] / "README.md"


def test_readme_python_blocks_run(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "the README has no Python example"
    monkeypatch.chdir(tmp_path)
    # The tutorial imports its example's module "from the repository root".
    monkeypatch.syspath_prepend(str(README.parent / "examples" / "panda_stack"))
    for code in blocks:
        exec(compile(code, str(README), "exec"), {})
    assert (tmp_path / "model.json").exists()

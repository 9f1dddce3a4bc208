"""The README's and docs/python.md's Python snippets run (each file's ```python blocks in order,
in one namespace, from a scratch folder that has examples/ and data/ beside it)."""
import os
import pathlib
import re

import pytest

from conftest import MESHES, SOURCE_DIR, need


def snippets(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("doc", ["README.md", "docs/python.md"])
def test_snippets_run(doc, tmp_path, monkeypatch):
    need(MESHES / "elephant.off")
    blocks = snippets(SOURCE_DIR / doc)
    assert blocks, f"{doc} has no ```python snippets"
    # Paths in the snippets are relative to the repository root, as a reader runs them.
    work = tmp_path / "repo"
    work.mkdir()
    for name in ("examples", "data"):
        os.symlink(SOURCE_DIR / name if name == "examples" else MESHES.parents[1], work / name)
    monkeypatch.chdir(work)
    namespace = {"__name__": "__snippet__"}
    for i, block in enumerate(blocks):
        try:
            exec(compile(block, f"{doc} snippet {i + 1}", "exec"), namespace)
        except Exception as e:
            raise AssertionError(f"{doc} snippet {i + 1} failed: {e!r}\n{block}") from e

"""notebooks/reward_exponents.ipynb is what notebooks/build_notebook.py
builds from its source, the percent-format script
notebooks/reward_exponents.py, with the outputs of a run; and it runs top to
bottom (its quick setting, DMARL_NOTEBOOK_QUICK=1)."""

from pathlib import Path

import nbclient
import nbformat
import pytest
from builders import load_script

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "notebooks" / "reward_exponents.ipynb"
STALE = "notebooks/reward_exponents.ipynb is stale: run python notebooks/build_notebook.py --execute"


def load_builder():
    return load_script("notebooks/build_notebook.py")


def cells(nb):
    return [(c.cell_type, c.get("id"), c.source) for c in nb.cells]


def test_the_builder_reads_the_percent_format():
    text = """# %% [markdown]
# # Title
#
# text with $x$

# %%
x = 1


def f():
    return x

# %% a titled cell
f()
"""
    assert load_builder().parse(text) == [
        ("markdown", "# Title\n\ntext with $x$"),
        ("code", "x = 1\n\n\ndef f():\n    return x"),
        ("code", "f()"),
    ]
    with pytest.raises(ValueError, match="line 1: text before"):
        load_builder().parse("import os\n# %%\n")
    with pytest.raises(ValueError, match="line 3: a Markdown cell's lines must be comments"):
        load_builder().parse("# %% [markdown]\n# ok\nnot a comment\n")


def test_committed_notebook_is_the_built_script_with_its_outputs():
    committed = nbformat.read(NOTEBOOK, as_version=4)
    built = load_builder().build()
    assert cells(committed) == cells(built), STALE
    assert committed.metadata["kernelspec"] == built.metadata["kernelspec"]
    code = [c for c in committed.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1)), STALE  # one run, top to bottom
    assert not [o for c in code for o in c.outputs if o.output_type == "error"]


@pytest.mark.slow
def test_notebook_executes_quick(monkeypatch, tmp_path):
    monkeypatch.setenv("DMARL_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    # The quick setting is compile-bound (8 programs); cheaper XLA compiles halve its time. Its
    # numbers mean nothing either way.
    monkeypatch.setenv("XLA_FLAGS", "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true")
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel draws inline, as in Jupyter
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()
    text = "\n".join(
        o.get("text", "") + str(o.get("data", {}).get("text/markdown", ""))
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
    )
    assert "QUICK=True" in text
    assert "**Quick setting" in text and "**Shapes.**" in text and "**Common beta.**" in text
    assert "**planar, n x beta.**" in text and "**scara, discrete vs continuous.**" in text
    images = sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert images >= 4

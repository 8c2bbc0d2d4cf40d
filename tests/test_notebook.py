"""notebooks/reward_exponents.ipynb runs top to bottom (its quick setting,
DMARL_NOTEBOOK_QUICK=1), and the committed copy is the one
notebooks/build_notebook.py generates."""

import pytest
import importlib.util
from pathlib import Path

import nbclient
import nbformat

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "notebooks" / "reward_exponents.ipynb"


def load_builder():
    spec = importlib.util.spec_from_file_location("build_notebook", ROOT / "notebooks" / "build_notebook.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_notebook_matches_its_builder():
    committed = nbformat.read(NOTEBOOK, as_version=4)
    built = load_builder().build()
    assert [(c.cell_type, c.source) for c in committed.cells] == [(c.cell_type, c.source) for c in built.cells], (
        "notebooks/reward_exponents.ipynb is stale: run python notebooks/build_notebook.py --execute")
    errors = [o for c in committed.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.output_type == "error"]
    assert not errors


@pytest.mark.slow
def test_notebook_executes_quick(monkeypatch, tmp_path):
    monkeypatch.setenv("DMARL_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    # The quick setting is compile-bound (8 programs); cheaper XLA compiles halve its time. Its
    # numbers mean nothing either way.
    monkeypatch.setenv("XLA_FLAGS", "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true")
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel draws inline, as in Jupyter
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    text = "\n".join(o.get("text", "") + str(o.get("data", {}).get("text/markdown", ""))
                     for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "QUICK=True" in text
    assert "**Common beta.**" in text and "discrete vs continuous" in text
    images = sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert images >= 4

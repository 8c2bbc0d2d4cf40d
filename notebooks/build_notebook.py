"""Builds notebooks/reward_exponents.ipynb from its source, the script
notebooks/reward_exponents.py in jupytext's percent format: a line
``# %%`` starts a code cell, ``# %% [markdown]`` a Markdown cell whose lines
are comments (``# `` stripped); blank lines around a cell are dropped.

    python notebooks/build_notebook.py            # write the notebook, no outputs
    python notebooks/build_notebook.py --execute  # write it with its outputs (about 1-2 min)

Edit the script, then run this with ``--execute`` (the repository keeps the
notebook with its outputs); tests/test_notebook.py checks that the
notebook's cells are the ones built here. Needs only nbformat (and nbclient
and ipykernel for ``--execute``); jupytext reads the same script but is not
needed.
"""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "reward_exponents.py"
TARGET = HERE / "reward_exponents.ipynb"
MARKER = re.compile(r"^# %%(?P<rest>.*)$")


def parse(text: str) -> list[tuple[str, str]]:
    """[(cell type, source)] of a percent-format script.

    Raises:
      ValueError: code before the first cell marker, or a Markdown cell line
        that is not a comment.
    """
    cells: list[tuple[str, list[str]]] = []
    for number, line in enumerate(text.splitlines(), 1):
        m = MARKER.match(line)
        if m:
            cells.append(("markdown" if m["rest"].strip().startswith("[markdown]") else "code", []))
        elif not cells:
            if line.strip():
                raise ValueError(f"line {number}: text before the first '# %%' cell marker")
        elif cells[-1][0] == "markdown" and line.strip():
            if not line.startswith("#"):
                raise ValueError(f"line {number}: a Markdown cell's lines must be comments")
            cells[-1][1].append(line[2:] if line.startswith("# ") else line[1:])
        else:
            cells[-1][1].append(line)
    return [(kind, "\n".join(lines).strip("\n")) for kind, lines in cells]


def build(source: Path = SOURCE) -> nbformat.NotebookNode:
    """The notebook of a percent-format script, without outputs; cell ids
    are the cells' positions, so that a rebuild changes no id."""
    cells = [
        (new_markdown_cell if kind == "markdown" else new_code_cell)(src, id=f"cell-{i:02d}")
        for i, (kind, src) in enumerate(parse(source.read_text()))
    ]
    nb = new_notebook(cells=cells)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    return nb


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--execute", action="store_true", help="run it and keep the outputs")
    p.add_argument("--out", default=str(TARGET))
    args = p.parse_args()
    nb = build()
    if args.execute:
        from nbclient import NotebookClient  # noqa: PLC0415 (only to execute)

        t0 = time.perf_counter()
        NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(HERE)}}).execute()
        print(f"executed in {time.perf_counter() - t0:.1f} s")
    nbformat.validate(nb)
    nbformat.write(nb, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

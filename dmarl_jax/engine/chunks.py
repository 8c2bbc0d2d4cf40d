"""The chunk store of a results folder, which makes a sweep resumable: one
file per finished chunk, tagged with the plan it belongs to, and a line of
``chunks/SHA256SUMS`` with its sha256 appended once it is written
(``sha256sum -c SHA256SUMS`` reads it too). The folder's other files:
:mod:`dmarl_jax.engine.store`."""

from __future__ import annotations

import io
import os
import zipfile
from pathlib import Path

import numpy as np

from dmarl_jax.engine import files

SUMS = "SHA256SUMS"


class FolderStore:
    """Chunk results as ``<folder>/chunks/<name>.npz``, each tagged with the
    plan it belongs to and its sha256 appended to ``chunks/SHA256SUMS`` once
    it is written, so that a resumed sweep reuses exactly the chunks of its
    own plan that verify (:func:`dmarl_jax.engine.execute.execute`'s store
    interface). ``rejected`` collects (chunk, reason) of every chunk that
    was there but did not verify; it is computed again."""

    def __init__(self, folder):
        self.dir = Path(folder) / "chunks"
        self._sums: dict | None = None
        self.rejected: list[tuple[str, str]] = []

    def path(self, name: str) -> Path:
        return self.dir / f"{name}.npz"

    def sums(self) -> dict:
        """``{file name: sha256}`` from SHA256SUMS (the last line of a name
        wins; a line cut by a kill is ignored)."""
        if self._sums is None:
            self._sums = {}
            try:
                text = (self.dir / SUMS).read_text(errors="replace")
            except FileNotFoundError:
                text = ""
            for line in text.split("\n")[:-1]:  # a last line without its newline was cut
                digest, sep, name = line.partition("  ")
                if sep and len(digest) == 64 and all(c in "0123456789abcdef" for c in digest) and name:
                    self._sums[name] = digest
        return self._sums

    def compact(self) -> None:
        """Rewrites SHA256SUMS with one whole line per chunk (a session's
        first step, before it appends)."""
        sums = self.sums()
        if self.dir.is_dir():
            files.atomic_write_text(self.dir / SUMS, "".join(f"{d}  {n}\n" for n, d in sorted(sums.items())))

    def load(self, name: str, plan_id: str, runs: int) -> dict | None:
        """The chunk's arrays, or None when it is missing, does not match
        its recorded sha256, or is not a chunk of this plan with ``runs``
        runs (then it is computed again)."""
        p = self.path(name)
        try:
            data = p.read_bytes()
        except FileNotFoundError:
            return None
        except OSError as err:
            return self._reject(name, f"unreadable ({err.strerror or err})")
        want = self.sums().get(p.name)
        if want is None:
            return self._reject(name, "no checksum recorded (written when the sweep was killed)")
        if files.sha256_hex(data) != want:
            return self._reject(name, "changed since it was written (sha256 differs from chunks/SHA256SUMS)")
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile):
            return self._reject(name, "not a readable npz")
        if str(arrays.pop("_plan", "")) != plan_id:
            return self._reject(name, "a chunk of another plan")
        if any(not k.startswith("_") and v.shape[:1] != (runs,) for k, v in arrays.items()):
            return self._reject(name, f"not {runs} runs")
        return arrays

    def _reject(self, name: str, reason: str) -> dict | None:
        """Notes why chunk ``name`` is not used; returns None (not loaded)."""
        if (name, reason) not in self.rejected:
            self.rejected.append((name, reason))
        return None

    def save(self, name: str, plan_id: str, arrays: dict) -> None:
        digest = files.atomic_save_npz(self.path(name), {**arrays, "_plan": np.asarray(plan_id)})
        with open(self.dir / SUMS, "a") as f:
            f.write(f"{digest}  {self.path(name).name}\n")
            f.flush()
            os.fsync(f.fileno())
        self.sums()[self.path(name).name] = digest

"""A sweep's folder: where a new sweep may write, the manifest, and what a
resume refuses."""

import json

import pytest

from dmarl_jax import config as C
from dmarl_jax.engine import folder, plan as plan_mod, store
from dmarl_jax.sweep import builtin_config_path

SMOKE = builtin_config_path("smoke.toml")


def test_check_new_accepts_only_new_empty_or_half_started_folders(tmp_path):
    folder.check_new(tmp_path / "new", ["smoke"])
    (tmp_path / "half").mkdir()
    for name in (".lock", "smoke.toml", ".meta.json.123.tmp"):  # what a sweep killed early leaves
        (tmp_path / "half" / name).write_text("")
    folder.check_new(tmp_path / "half", ["smoke"])
    (tmp_path / "half" / "manifest.json").write_text("{}")
    with pytest.raises(folder.FolderError, match="continue it with --resume"):
        folder.check_new(tmp_path / "half", ["smoke"])
    (tmp_path / "file").write_text("")
    with pytest.raises(folder.FolderError, match="not a folder"):
        folder.check_new(tmp_path / "file", ["smoke"])


def test_manifest_round_trip_and_resume_checks(tmp_path):
    cfg = C.load(SMOKE)
    p = plan_mod.plan([cfg], chunk_runs=4)
    m = folder.manifest(p)
    store.atomic_write_text(tmp_path / "manifest.json", json.dumps(m))
    (tmp_path / "smoke.toml").write_text(C.dumps(cfg))
    m = folder.read_manifest(tmp_path)
    assert folder.config_paths(tmp_path, m) == [str(tmp_path / "smoke.toml")]
    assert folder.stored_chunk_runs(m) == {"smoke-0": 4}
    folder.check_resume(tmp_path, p, m, [C.dumps(cfg)])
    other = C.set_value(cfg, "agent.gamma", 0.5)
    with pytest.raises(folder.FolderError, match=r"first difference: -gamma = 0.9"):
        folder.check_resume(tmp_path, plan_mod.plan([other], chunk_runs=4), m, [C.dumps(other)])
    with pytest.raises(folder.FolderError, match="chunk plan differs"):
        folder.check_resume(tmp_path, plan_mod.plan([cfg], chunk_runs=8), m, [C.dumps(cfg)])
    with pytest.raises(folder.FolderError, match="code that computes the numbers"):
        folder.check_resume(tmp_path, p, {**m, "code": "0"}, [C.dumps(cfg)])
    folder.check_resume(tmp_path, p, {**m, "code": "0"}, [C.dumps(cfg)], force=True)
    store.atomic_write_text(tmp_path / "manifest.json", json.dumps({**m, "version": 99}))
    with pytest.raises(folder.FolderError, match="manifest version 99"):
        folder.read_manifest(tmp_path)
    with pytest.raises(folder.FolderError, match="no readable manifest.json"):
        folder.read_manifest(tmp_path / "nowhere")

"""A sweep's folder: where a new sweep may write, the manifest, and what a
resume refuses."""

import re

import pytest

from dmarl_jax import config as C
from dmarl_jax.engine import files, folder, owned, plan as plan_mod, resume

SMOKE = C.shipped_path("smoke.toml")


def test_check_new_accepts_only_new_empty_or_its_own_half_started_folders(tmp_path):
    folder.check_new(tmp_path / "new")
    half = tmp_path / "half"
    half.mkdir()
    folder.check_new(half)  # empty
    # What a sweep killed before its manifest leaves: its empty lock, a temporary, a config it
    # saved and the ledger that records it.
    (half / ".lock").write_text("")
    (half / f"{files.TEMP_PREFIX}meta.json.x1y2").write_text("{")
    folder.write_configs(half, ["smoke"], [C.dumps(C.load(SMOKE))])
    assert (half / owned.LEDGER).is_file()
    folder.check_new(half, ["smoke.toml"])
    # Its config edited (the header line kept, a comment added and a value changed): the user's now.
    saved = (half / "smoke.toml").read_text()
    edited = saved.replace("restarts = ", "# mine\nrestarts = 1 + ", 1).encode()
    assert edited != saved.encode() and folder.own_config(half / "smoke.toml") is not None
    (half / "smoke.toml").write_bytes(edited)
    with pytest.raises(folder.FolderError, match=rf"{re.escape(str(half / 'smoke.toml'))}: exists and is not a file"):
        folder.check_new(half, ["smoke.toml"])
    with pytest.raises(folder.FolderError, match="smoke.toml"):
        folder.write_configs(half, ["smoke"], [C.dumps(C.load(SMOKE))])
    assert (half / "smoke.toml").read_bytes() == edited
    (half / "smoke.toml").write_text(saved)
    (half / "manifest.json").write_text("{}")
    with pytest.raises(folder.FolderError, match="continue it with --resume"):
        folder.check_new(half)
    (tmp_path / "file").write_text("")
    with pytest.raises(folder.FolderError, match="it exists and is not a folder"):
        folder.check_new(tmp_path / "file")


@pytest.mark.parametrize(
    "name, content",
    [
        ("smoke.toml", None),  # the user's own config, kept in the folder later given as --out
        ("notes.tmp", "mine"),  # a user's file with a temporary-looking name
        (".lock", "not empty"),
        ("data.csv", "a,b\n"),
    ],
)
def test_check_new_refuses_a_folder_holding_a_file_it_did_not_write(tmp_path, name, content):
    out = tmp_path / "mine"
    out.mkdir()
    path = out / name
    path.write_text(SMOKE.read_text() if content is None else content)
    before = path.read_bytes()
    with pytest.raises(folder.FolderError, match=rf"did not write \('{re.escape(name)}'\).*choose another --out"):
        folder.check_new(out)
    assert path.read_bytes() == before


def test_a_folder_name_longer_than_the_file_system_allows_is_refused(tmp_path):
    with pytest.raises(folder.FolderError, match="has 256 bytes, more than the 255"):
        folder.check_new(tmp_path / ("x" * 256) / "out")


def test_manifest_round_trip_and_resume_checks(tmp_path):
    cfg = C.load(SMOKE)
    p = plan_mod.plan([cfg], chunk_runs=4)
    m = folder.manifest(p, [C.dumps(cfg)])
    files.atomic_write_text(tmp_path / "manifest.json", files.json_text(m))
    (tmp_path / "smoke.toml").write_text(C.dumps(cfg))  # not under the library's header: restored
    m = folder.read_manifest(tmp_path)
    assert resume.resume_config_paths(tmp_path, m) == [str(tmp_path / "smoke.toml")]
    assert folder.own_config(tmp_path / "smoke.toml") == (1, 1, C.dumps(cfg))
    assert resume.stored_chunk_runs(m) == {"smoke-0": 4}
    resume.check_resume(tmp_path, p, m, [C.dumps(cfg)])
    other = C.set_value(cfg, "agent.gamma", 0.5)
    with pytest.raises(folder.FolderError, match=r"first difference: -gamma = 0.9"):
        resume.check_resume(tmp_path, plan_mod.plan([other], chunk_runs=4), m, [C.dumps(other)])
    with pytest.raises(folder.FolderError, match="chunk plan differs"):
        resume.check_resume(tmp_path, plan_mod.plan([cfg], chunk_runs=8), m, [C.dumps(cfg)])
    with pytest.raises(folder.FolderError, match="code that computes the numbers"):
        resume.check_resume(tmp_path, p, {**m, "code": "0"}, [C.dumps(cfg)])
    resume.check_resume(tmp_path, p, {**m, "code": "0"}, [C.dumps(cfg)], force=True)
    files.atomic_write_text(tmp_path / "manifest.json", files.json_text({**m, "version": 99}))
    with pytest.raises(folder.DamagedManifestError, match="version 99"):
        folder.read_manifest(tmp_path)
    with pytest.raises(folder.FolderError, match="no manifest.json there"):
        folder.read_manifest(tmp_path / "nowhere")

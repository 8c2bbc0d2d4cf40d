"""A results folder written before config keys were added (the pose goals'
env.angle_tolerance and env.angle_scale): ``--resume`` fills them with their
defaults where those change no number, says so in one line and records it
in the manifest, and ends with the arrays of an uninterrupted run; where
the defaults would change the numbers the refusal's advice can be followed."""

import dataclasses
import shutil

import numpy as np
import pytest
from builders import assert_same

from dmarl_jax import config as C, sweep
from dmarl_jax.engine import files, folder, plan as plan_mod, resume, store
from dmarl_jax.engine.chunks import SUMS, FolderStore
from dmarl_jax.engine.folder import FolderError

SMOKE = C.shipped_path("smoke.toml")
ARGS = ["--config", str(SMOKE), "--chunk-runs", "4", "--quiet"]  # 4 settings x 4 restarts: 4 chunks
ADDED = {"env.angle_tolerance": 0.2, "env.angle_scale": 0.1}


def older(cfg: dict) -> dict:
    """The config as a version without the added keys held it."""
    return {s: {k: v for k, v in body.items() if f"{s}.{k}" not in ADDED} for s, body in cfg.items()}


def older_text(text: str) -> str:
    """The saved TOML as such a version wrote it: the added keys' lines gone."""
    lines = text.splitlines(keepends=True)
    kept = [line for line in lines if line.split(" = ")[0] not in {k.split(".")[1] for k in ADDED}]
    assert len(lines) - len(kept) == len(ADDED)
    return "".join(kept)


def make_older(out, drop_chunk: bool = True) -> str:
    """Rewrites a folder the current code wrote as an older version would have
    written it (stopped before its last chunk): the saved configs and the
    manifest's texts without the added keys, the hashes and plan id of those
    configs, every chunk sealed with that plan id, another code fingerprint.
    Returns the old plan id."""
    m = store.read_json(out / "manifest.json")
    cfg = C.load(out / m["experiments"][0]["config"])
    p = plan_mod.plan([cfg], chunk_runs_of=resume.stored_chunk_runs(m), force=True)
    (e,) = p.experiments
    old_hash = plan_mod.config_hash(older(cfg), e.trace_episodes, e.return_q)
    assert old_hash != e.hash
    old_id = dataclasses.replace(p, experiments=[dataclasses.replace(e, hash=old_hash)]).id
    assert m["plan_id"] == p.id != old_id
    rec = m["experiments"][0]
    rec.update(hash=old_hash, text=older_text(rec["text"]))
    m.update(plan_id=old_id, code="an older version's")
    (out / rec["config"]).write_text(folder.config_file_text(1, 1, rec["name"], rec["text"]))
    files.atomic_write_text(out / "manifest.json", files.json_text(m))
    chunks = FolderStore(out)
    names = sorted(n.removesuffix(".npz") for n in chunks.sums())
    arrays = {n: dict(np.load(chunks.path(n))) for n in names}
    (out / "chunks" / SUMS).unlink()
    for n in names[:-1] if drop_chunk else names:
        arrays[n].pop("_plan")
        chunks.save(n, old_id, arrays[n])
    if drop_chunk:
        chunks.path(names[-1]).unlink()
    for name in ("meta.json", "summary.csv", "results.npz", "plots"):
        shutil.rmtree(out / name) if (out / name).is_dir() else (out / name).unlink(missing_ok=True)
    return old_id


@pytest.mark.slow
def test_an_older_folder_resumes_with_the_added_keys_defaults(tmp_path, capsys):
    out = tmp_path / "run"
    assert sweep.main([*ARGS, "--out", str(out)]) == 0
    want = store.load(out)["arrays"]
    old_id = make_older(out)
    capsys.readouterr()
    # The older code's fingerprint: refused as any change of code is, with advice that works.
    assert sweep.main(["--resume", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--force to resume anyway" in err and "differs" not in err, err
    assert sweep.main(["--resume", str(out), "--force", "--quiet"]) == 0
    said = [line for line in capsys.readouterr().err.splitlines() if "angle_tolerance" in line]
    assert len(said) == 1 and "env.angle_tolerance = 0.2, env.angle_scale = 0.1" in said[0], said
    m = store.read_json(out / "manifest.json")
    assert m["plan_id"] == old_id and m["experiments"][0]["filled_defaults"] == ADDED
    meta = store.read_json(out / "meta.json")
    assert meta["sessions"][-1]["chunks_run"] == 1  # the chunk the older folder kept is used
    assert_same(store.load(out)["arrays"], want)
    # Once more: the record stands, and the folder is complete.
    assert sweep.main(["--resume", str(out), "--force"]) == 0
    assert "nothing to compute" in capsys.readouterr().err


def _older_manifest(cfg, texts):
    """A manifest as an older version would have written it for ``cfg``, and the current plan."""
    p = plan_mod.plan([cfg], force=True)
    m = folder.manifest(p, texts)
    (e,) = p.experiments
    old_hash = plan_mod.config_hash(older(cfg), e.trace_episodes, e.return_q)
    m["experiments"][0].update(hash=old_hash, text=older_text(texts[0]))
    m["plan_id"] = dataclasses.replace(p, experiments=[dataclasses.replace(e, hash=old_hash)]).id
    return p, m


def test_the_check_fills_the_defaults_and_records_them(tmp_path):
    cfg = C.apply_sets(C.load(SMOKE), C.parse_sets(["experiment.restarts=2"]))
    texts = [C.dumps(cfg)]
    p, m = _older_manifest(cfg, texts)
    said = []
    resume.check_resume(tmp_path, p, m, texts, log=said.append, writer=True)
    assert p.id == m["plan_id"] and len(said) == 1
    assert store.read_json(tmp_path / "manifest.json")["experiments"][0]["filled_defaults"] == ADDED
    # Another value than the default is a difference, named as any other.
    changed = C.apply_sets(cfg, C.parse_sets(["env.angle_scale=0.5"]))
    p2 = plan_mod.plan([changed], force=True)
    with pytest.raises(FolderError, match=r"first difference: \+angle_scale = 0.5\); resume with the same config"):
        resume.check_resume(tmp_path, p2, m, [C.dumps(changed)], writer=False)


def test_where_the_defaults_change_the_numbers_the_advice_is_an_older_version(tmp_path):
    cfg = C.apply_sets(C.load("puma560_pose"), C.parse_sets(["experiment.restarts=2"]))
    texts = [C.dumps(cfg)]
    p, m = _older_manifest(cfg, texts)
    with pytest.raises(FolderError) as err:
        resume.check_resume(tmp_path, p, m, texts, writer=True)
    message = str(err.value)
    assert "saved before env.angle_tolerance, env.angle_scale existed" in message
    assert "the dmarl_jax version that started it" in message and "--set" not in message
    assert not (tmp_path / "manifest.json").exists()

"""Edges of the results folder's files, on folders written by hand (no
training): is_complete, a complete folder of two experiments read back, the
records it is checked against, the chunk store's SHA256SUMS, the manifest
of a plan and of a merge and the checks read_manifest makes, the saved
configs' headers, the default --out, and a merge of two shard folders:
its meta.json, its refusal of a taken --out, and the meta.json an
interrupted merge leaves."""

import hashlib
import json
import os
import types
from pathlib import Path

import numpy as np
import pytest
from builders import shard_folder, tiny

from dmarl_jax import config as C
from dmarl_jax.config import grids
from dmarl_jax.engine import files, final, folder, plan as plan_mod, resume, shards as shards_mod, store
from dmarl_jax.engine.chunks import SUMS, FolderStore
from dmarl_jax.engine.execute import ExperimentResult
from dmarl_jax.report import tables


def write_json(path: Path, value: dict) -> None:
    """A JSON object as the library writes it (sealed with its sha256)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    files.atomic_write_text(path, files.json_text(value))


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


# -- is_complete -------------------------------------------------------------------


def test_is_complete_only_for_a_readable_meta_json_saying_complete(tmp_path):
    assert store.is_complete(tmp_path) is False  # no meta.json
    write_json(tmp_path / "meta.json", {"version": store.META_VERSION, "complete": True})
    assert store.is_complete(tmp_path) is True
    write_json(tmp_path / "meta.json", {"version": store.META_VERSION, "complete": False})
    assert store.is_complete(tmp_path) is False
    (tmp_path / "meta.json").write_text(json.dumps({"version": store.META_VERSION, "complete": True}))
    assert store.is_complete(tmp_path) is False  # not sealed: not the library's file


# -- a complete folder written by hand ----------------------------------------------


def complete_folder(out: Path, arrays=None, edit=lambda meta: None) -> dict:
    """A complete folder of two experiments: ``a`` (2 settings x 3 restarts) and ``b``
    (1 setting x 2 restarts), 4 episodes. Returns the arrays written."""
    if arrays is None:
        arrays = {"a.steps": np.arange(24, dtype=np.int32).reshape(2, 3, 4), "b.steps": np.full((1, 2, 4), 7, np.int32)}
    rows = [
        {"experiment": "a", "setting": 0, "mean": 1.5},
        {"experiment": "a", "setting": 1, "mean": 2.0},
        {"experiment": "b", "setting": 0, "mean": "-"},
    ]
    text = files.csv_text(rows)
    record, npz = store.final_record(text, arrays)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.csv").write_text(text)
    (out / "results.npz").write_bytes(npz)
    meta = {
        "version": store.META_VERSION,
        "complete": True,
        "files": record,
        "experiments": [
            {"name": "a", "settings": [{}, {}], "restarts": 3},
            {"name": "b", "settings": [{}], "restarts": 2},
        ],
    }
    edit(meta)
    write_json(out / "meta.json", meta)
    return arrays


def test_a_complete_folder_of_two_experiments_of_other_shapes_reads_back(tmp_path):
    arrays = complete_folder(tmp_path)
    got = store.load(tmp_path)
    assert got["meta"]["complete"] is True and [e["name"] for e in got["meta"]["experiments"]] == ["a", "b"]
    assert sorted(got["arrays"]) == ["a.steps", "b.steps"]
    for k, v in arrays.items():
        np.testing.assert_array_equal(got["arrays"][k], v)
    assert got["summary"] == [
        {"experiment": "a", "setting": 0, "mean": 1.5},
        {"experiment": "a", "setting": 1, "mean": 2.0},
        {"experiment": "b", "setting": 0, "mean": "-"},
    ]
    rec = got["meta"]["files"]
    assert rec["summary.csv"]["rows"] == 3 and rec["summary.csv"]["columns"] == ["experiment", "setting", "mean"]
    assert rec["summary.csv"]["sha256"] == sha((tmp_path / "summary.csv").read_bytes())
    assert rec["results.npz"]["sha256"] == sha((tmp_path / "results.npz").read_bytes())
    assert rec["results.npz"]["arrays"] == {
        "a.steps": {"shape": [2, 3, 4], "dtype": "int32"},
        "b.steps": {"shape": [1, 2, 4], "dtype": "int32"},
    }


def test_a_complete_meta_json_without_its_experiments_is_refused(tmp_path):
    complete_folder(tmp_path, edit=lambda meta: meta.pop("experiments"))
    with pytest.raises(store.CorruptResultsError, match="says complete but records no files or experiments"):
        store.load(tmp_path)


def test_an_array_whose_recorded_shape_differs_is_refused(tmp_path):
    def edit(meta):
        meta["files"]["results.npz"]["arrays"]["a.steps"]["shape"] = [2, 3, 5]

    complete_folder(tmp_path, edit=edit)
    with pytest.raises(store.CorruptResultsError, match="array 'a.steps' has shape"):
        store.load(tmp_path)


def test_results_holding_a_pickled_object_are_refused_not_unpickled(tmp_path):
    obj = np.empty((2, 3, 4), object)
    obj[...] = [{"x": 1}]
    complete_folder(tmp_path, arrays={"a.steps": obj, "b.steps": np.zeros((1, 2, 4), np.int32)})
    with pytest.raises(store.CorruptResultsError, match="results.npz is unreadable"):
        store.load(tmp_path)


# -- the chunk store ------------------------------------------------------------------------


def chunk(runs=2, **extra):
    return {"steps": np.arange(runs * 3, dtype=np.int32).reshape(runs, 3), "_run_s": np.float64(0.25), **extra}


def test_a_saved_chunk_with_a_scalar_time_loads_back_in_the_same_session(tmp_path):
    st = FolderStore(tmp_path)
    st.dir.mkdir()
    st.compact()  # a session's first step reads SHA256SUMS (none yet)
    assert st.sums() == {}
    st.save("e-0-0", "plan", chunk())
    got = st.load("e-0-0", "plan", 2)
    assert got is not None and st.rejected == []
    np.testing.assert_array_equal(got["steps"], chunk()["steps"])
    assert float(got["_run_s"]) == 0.25
    # Another session reads the same.
    again = FolderStore(tmp_path).load("e-0-0", "plan", 2)
    assert again is not None and sorted(again) == ["_run_s", "steps"]


def test_sha256sums_lines_that_are_not_a_digest_and_a_name_are_ignored(tmp_path):
    st = FolderStore(tmp_path)
    st.dir.mkdir()
    good = "0123456789abcdef" * 4
    lines = [
        good + "  ok.npz",
        "abc123  short.npz",  # too short
        "X" * 64 + "  capital.npz",  # not hex
        good.upper() + "  upper.npz",  # hex, but not as sha256sum writes it
        good + " one-space.npz",  # one space
        good + "  ",  # no name
    ]
    (st.dir / SUMS).write_bytes(b"\xff\xfe\x00 not text\n" + "\n".join(lines).encode() + b"\n")
    assert st.sums() == {"ok.npz": good}
    assert FolderStore(tmp_path / "nowhere").sums() == {}


def test_compact_writes_one_sha256sum_line_per_chunk_the_last_one_winning(tmp_path):
    st = FolderStore(tmp_path)
    st.dir.mkdir()
    st.save("e-0-1", "plan", chunk())
    st.save("e-0-0", "plan", chunk(runs=1))
    first = sha(st.path("e-0-0").read_bytes())
    st.save("e-0-0", "plan", chunk(runs=3))  # written again: a second line for it
    second = sha(st.path("e-0-0").read_bytes())
    assert first != second
    fresh = FolderStore(tmp_path)
    fresh.compact()
    text = (st.dir / SUMS).read_text()
    assert text == f"{second}  e-0-0.npz\n{sha(st.path('e-0-1').read_bytes())}  e-0-1.npz\n"
    assert FolderStore(tmp_path).load("e-0-0", "plan", 3) is not None


def test_a_recorded_chunk_without_a_plan_or_holding_a_pickle_is_computed_again(tmp_path):
    st = FolderStore(tmp_path)
    st.dir.mkdir()
    digest = files.atomic_save_npz(st.path("e-0-0"), chunk())  # no _plan entry
    obj = np.empty(2, object)
    obj[:] = [{"x": 1}, {"x": 2}]
    pickled = files.atomic_save_npz(st.path("e-0-1"), {**chunk(), "_plan": np.asarray("plan"), "steps": obj})
    (st.dir / SUMS).write_text(f"{digest}  e-0-0.npz\n{pickled}  e-0-1.npz\n")
    assert st.load("e-0-0", "plan", 2) is None
    assert st.load("e-0-1", "plan", 2) is None
    assert st.rejected == [("e-0-0", "a chunk of another plan"), ("e-0-1", "not a readable npz")]


# -- configs saved in a folder ------------------------------------------------------------


def test_saved_configs_carry_their_place_and_name(tmp_path):
    folder.write_configs(tmp_path, ["first", "second", "third"], ["a = 1\n", "b = 2\n", "c = 3\n"])
    assert folder.own_config(tmp_path / "first.toml") == (1, 3, "a = 1\n")
    assert folder.own_config(tmp_path / "second.toml") == (2, 3, "b = 2\n")
    assert folder.own_config(tmp_path / "third.toml") == (3, 3, "c = 3\n")
    head = (tmp_path / "second.toml").read_text().split("\n")[0]
    assert "experiment 2 of 3, second, as run" in head


def test_resume_restores_only_the_configs_that_differ(tmp_path):
    m = {
        "experiments": [
            {"name": "first", "config": "first.toml", "text": "a = 1\n"},
            {"name": "second", "config": "second.toml", "text": "b = 2\n"},
        ]
    }
    folder.write_configs(tmp_path, ["first", "second"], ["a = 1\n", "b = 2\n"])
    logged = []
    got = resume.resume_config_paths(tmp_path, m, logged.append)
    assert got == [str(tmp_path / "first.toml"), str(tmp_path / "second.toml")] and logged == []
    (tmp_path / "second.toml").write_bytes(b"\xff\xfe not text")
    resume.resume_config_paths(tmp_path, m, logged.append)
    assert len(logged) == 1 and "second.toml" in logged[0]
    assert folder.own_config(tmp_path / "second.toml") == (2, 2, "b = 2\n")
    assert "experiment 2 of 2, second, as run" in (tmp_path / "second.toml").read_text()


def test_default_out_is_a_new_dated_folder_under_runs(tmp_path, monkeypatch):
    import datetime as real_dt

    fixed = real_dt.datetime(2024, 1, 2, 3, 4, 5)
    monkeypatch.setattr(folder, "dt", types.SimpleNamespace(datetime=types.SimpleNamespace(now=lambda: fixed)))
    monkeypatch.chdir(tmp_path)
    assert folder.default_out() == Path("runs") / "sweep-20240102-030405"
    (tmp_path / "runs" / "sweep-20240102-030405").mkdir(parents=True)
    assert folder.default_out() == Path("runs") / "sweep-20240102-030405-2"
    (tmp_path / "runs" / "sweep-20240102-030405-2").mkdir()
    assert folder.default_out() == Path("runs") / "sweep-20240102-030405-3"


# -- manifests ----------------------------------------------------------------------------


def swept(**over):
    cfg = tiny(over)  # 2 restarts, 4 episodes
    return C.set_sweep_value(cfg, "grid", {"agent.alpha": [0.1, 0.5]}, source="test")


def test_the_manifest_records_each_experiments_layout(tmp_path):
    cfg = swept()
    p = plan_mod.plan([cfg], chunk_runs=2)
    m = folder.manifest(p, ["text of run"], code="abc")
    # 2 settings x 2 restarts = 4 runs in one group, chunks of 2: 2 chunks.
    assert m == {
        "version": folder.MANIFEST_VERSION,
        "kind": "sweep",
        "plan_id": p.id,
        "code": "abc",
        "experiments": [
            {
                "name": "run",
                "hash": p.experiments[0].hash,
                "config": "run.toml",
                "text": "text of run",
                "settings": 2,
                "restarts": 2,
                "groups": [{"group": 0, "settings": 2, "runs": 4, "chunk_runs": 2, "chunks": 2}],
            }
        ],
        "chunks": 2,
        "estimate": p.estimate,
        "shard": None,
    }
    assert m["estimate"]["runs"] == 4
    # Shard 1 of 3 holds setting 1 only: 2 runs in one chunk.
    sharded = plan_mod.plan([cfg], chunk_runs=2, shard=(1, 3))
    m = folder.manifest(sharded, ["t"], code="abc")
    assert m["shard"] == "1/3" and m["chunks"] == 1
    assert m["experiments"][0]["settings"] == 1 and m["experiments"][0]["groups"][0]["runs"] == 2
    assert folder.shard_text((0, 4)) == "0/4" and folder.shard_text(None) is None
    write_json(tmp_path / "manifest.json", m)
    assert folder.read_manifest(tmp_path) == m


def test_a_merge_manifest_reads_back(tmp_path):
    cfg = tiny()
    merged = [ExperimentResult(cfg=cfg, overrides=[{}], arrays={}, compile_s=0.0, run_s=0.0, run_steps=0)]
    m = shards_mod.merge_manifest([tmp_path / "s0", "s1"], merged)
    assert m == {
        "version": folder.MANIFEST_VERSION,
        "kind": "merge",
        "merged_from": [str(tmp_path / "s0"), os.path.abspath("s1")],
        "experiments": [{"name": "run", "config": "run.toml", "text": C.dumps(cfg)}],
    }
    write_json(tmp_path / "manifest.json", m)
    assert folder.read_manifest(tmp_path) == m


def sweep_manifest(**changes) -> dict:
    m = {
        "version": folder.MANIFEST_VERSION,
        "kind": "sweep",
        "plan_id": "p",
        "code": "c",
        "shard": None,
        "experiments": [{"name": "run", "config": "run.toml", "text": "t", "hash": "h", "groups": []}],
    }
    m.update(changes)
    return m


@pytest.mark.parametrize(
    "what, m",
    [
        ("another kind", sweep_manifest(kind="other", merged_from=[])),
        ("a sweep without its plan", {k: v for k, v in sweep_manifest().items() if k != "plan_id"}),
        ("experiments not a list", sweep_manifest(experiments={"name": "run"})),
        (
            "an experiment without its text",
            sweep_manifest(experiments=[{"name": "run", "config": "run.toml", "hash": "h", "groups": []}]),
        ),
        (
            "a sweep's experiment without its groups",
            sweep_manifest(experiments=[{"name": "run", "config": "run.toml", "text": "t", "hash": "h"}]),
        ),
        (
            "a merge without its shards",
            {
                "version": folder.MANIFEST_VERSION,
                "kind": "merge",
                "experiments": [{"name": "run", "config": "run.toml", "text": "t"}],
            },
        ),
    ],
)
def test_read_manifest_refuses_a_manifest_lacking_what_the_library_writes(tmp_path, what, m):
    write_json(tmp_path / "manifest.json", m)
    with pytest.raises(folder.DamagedManifestError, match="lacks entries the library writes"):
        folder.read_manifest(tmp_path)
    write_json(tmp_path / "manifest.json", sweep_manifest())
    assert folder.read_manifest(tmp_path)["plan_id"] == "p"


def test_read_manifest_of_a_folder_without_one(tmp_path):
    (tmp_path / ".lock").write_bytes(b"")
    folder.write_configs(tmp_path, ["run"], ["a = 1\n"])
    with pytest.raises(folder.FolderError, match="stopped before it planned anything"):
        folder.read_manifest(tmp_path)
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(folder.FolderError, match="no manifest.json there"):
        folder.read_manifest(tmp_path)


# -- merging shard folders -------------------------------------------------------------------


@pytest.fixture
def shards(tmp_path):
    cfg = swept()
    for k in range(2):
        shard_folder(tmp_path / f"s{k}", cfg, k, 2, run_s=0.5 + k, offset=k)
    return [tmp_path / "s0", tmp_path / "s1"]


#: summary.csv's rows as the sweep writes them; no figures (they are not what is tested here).
REPORT = final.Report(rows=tables.summary_rows, figures=None)


def test_a_merged_folders_meta_json(tmp_path, shards):
    out = tmp_path / "m"
    merged, names = shards_mod.merge_into(out, shards, ["dmarl_jax.sweep", "--merge"], REPORT)
    assert names == ["0/2", "1/2"]
    meta = store.read_meta(out)
    assert set(meta) == {
        "version",
        "complete",
        "command",
        "merged_from",
        "shards",
        "compile_s",
        "run_s",
        "plots",
        "plot_errors",
        "files",
        "experiments",
        "finished",
    }
    assert meta["complete"] is True and meta["version"] == store.META_VERSION
    assert meta["command"] == ["dmarl_jax.sweep", "--merge"]
    assert meta["merged_from"] == [os.path.abspath(s) for s in shards] and meta["shards"] == ["0/2", "1/2"]
    assert meta["compile_s"] == pytest.approx(1.0 + 2.0) and meta["run_s"] == pytest.approx(0.5 + 1.5)
    # Settings back in the sweep's order: shard 0 held setting 0, shard 1 setting 1.
    arrays = store.load(out)["arrays"]
    assert arrays["run.steps"].shape == (2, 2, 4) and [r.overrides for r in merged] == [grids.expand(swept())]
    assert folder.read_manifest(out)["kind"] == "merge"


def test_a_merge_refuses_an_out_holding_a_users_file(tmp_path, shards):
    out = tmp_path / "m"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(folder.FolderError, match="did not write"):
        shards_mod.merge_into(out, shards, ["x"], REPORT)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_a_merge_stopped_before_its_final_files_leaves_meta_json_incomplete(tmp_path, shards, monkeypatch):
    def fail(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(final, "write_final", fail)
    out = tmp_path / "m"
    with pytest.raises(OSError, match="disk full"):
        shards_mod.merge_into(out, shards, ["x"], REPORT)
    meta = store.read_meta(out)
    assert meta["complete"] is False and not store.is_complete(out)
    with pytest.raises(store.IncompleteResultsError):
        store.load(out)


def test_merge_puts_the_settings_back_in_the_sweeps_order_whatever_the_order_given(shards):
    for given in (shards, shards[::-1]):
        merged, names = shards_mod.merge(given)
        assert names == ["0/2", "1/2"]
        (r,) = merged
        np.testing.assert_array_equal(r.arrays["total_steps"], [[100, 100], [101, 101]])
        assert r.arrays["total_steps"].dtype == np.int32 and r.arrays["steps"].dtype == np.int32
        assert r.arrays["success"].dtype == np.bool_
        # Each shard ran 7 steps x 1 setting x 2 restarts (+ k, to tell them apart); times add up.
        assert r.run_steps == 14 + 15 and r.compile_s == pytest.approx(3.0) and r.run_s == pytest.approx(2.0)


def test_merge_leaves_out_an_array_only_some_shards_hold(tmp_path):
    cfg = swept()
    shard_folder(tmp_path / "s0", cfg, 0, 2, run_s=0.5, offset=0, extra={"q_tables": np.zeros((1, 2, 3), np.float32)})
    shard_folder(tmp_path / "s1", cfg, 1, 2, run_s=0.5, offset=1)
    (r,) = shards_mod.merge([tmp_path / "s0", tmp_path / "s1"])[0]
    assert sorted(r.arrays) == ["steps", "success", "total_steps"]


@pytest.mark.parametrize("parts", [[(0, 2), (0, 2)], [(0, 2), (1, 3)], [(1, 2)]])
def test_merge_refuses_shards_that_are_not_each_of_one_split_once(tmp_path, parts):
    cfg = C.set_sweep_value(tiny(), "grid", {"agent.alpha": [0.1, 0.3, 0.5]}, source="test")
    paths = []
    for j, (k, n) in enumerate(parts):
        shard_folder(tmp_path / f"s{j}", cfg, k, n, run_s=0.5, offset=k)
        paths.append(tmp_path / f"s{j}")
    with pytest.raises(folder.FolderError, match="allowed: each of 0/N to N-1/N once"):
        shards_mod.merge(paths)


# -- rebuilding a damaged manifest from the saved configs ----------------------------------


def test_rebuild_sources_orders_the_saved_configs_and_reads_the_recorded_plan(tmp_path):
    folder.write_configs(tmp_path, ["first", "second"], ["a = 1\n", "b = 2\n"])
    # A config saved by a sweep of three experiments, left over: not part of this one.
    (tmp_path / "old.toml").write_text(folder.config_file_text(1, 3, "old", "c = 3\n"))
    write_json(
        tmp_path / "meta.json",
        {
            "version": store.META_VERSION,
            "complete": False,
            "plan_id": "p",
            "code": "c",
            "shard": "1/2",
            "chunk_runs": {"first-0": 4},
            "other": 1,
        },
    )
    paths, recorded = resume.rebuild_sources(tmp_path)
    assert paths == [str(tmp_path / "first.toml"), str(tmp_path / "second.toml")]
    assert recorded == {"plan_id": "p", "code": "c", "shard": "1/2", "chunk_runs": {"first-0": 4}}
    (tmp_path / "meta.json").write_text("{ cut")
    assert resume.rebuild_sources(tmp_path) == (paths, {})
    (tmp_path / "meta.json").unlink()
    assert resume.rebuild_sources(tmp_path) == (paths, {})


def test_rebuild_sources_refuses_configs_that_do_not_make_a_whole_sweep(tmp_path):
    with pytest.raises(folder.FolderError, match="do not make a whole sweep"):
        resume.rebuild_sources(tmp_path)  # none at all
    (tmp_path / "first.toml").write_text(folder.config_file_text(1, 2, "first", "a = 1\n"))
    with pytest.raises(folder.FolderError, match="do not make a whole sweep"):
        resume.rebuild_sources(tmp_path)  # experiment 2 of 2 is missing

"""Merging shard folders puts every setting back at its row of the sweep by
the shards' indices (K of K/N), never by the folders' names or the order
given: folders whose names sort otherwise than their indices ("b" holding
shard 0 and "a" shard 1; "s10" < "s2" among 12 shards), in any order, with
uneven shards; the merged folder's arrays and summary; and the refusals of
shards that are not each of one split once."""

import csv
import io
import itertools
import random
from pathlib import Path

import builders
import numpy as np
import pytest
from builders import tiny

from dmarl_jax import config as C
from dmarl_jax.config import grids
from dmarl_jax.engine import files, final, folder, shards as shards_mod, store
from dmarl_jax.report import tables

REPORT = final.Report(rows=tables.summary_rows, figures=None)


def sweep_of(n_settings: int) -> dict:
    """A tiny config swept over ``n_settings`` learning rates."""
    alphas = [round(0.05 + 0.05 * i, 2) for i in range(n_settings)]
    return C.set_sweep_value(tiny(), "grid", {"agent.alpha": alphas}, source="test")


def shard_folder(out: Path, cfg: dict, k: int, n: int) -> None:
    """:func:`builders.shard_folder` with final_distance = i + restart / 10
    for setting i of the whole sweep."""
    R, K = cfg["experiment"]["restarts"], cfg["experiment"]["episodes"]
    index = np.arange(k, len(grids.expand(cfg)), n)
    distance = (index[:, None, None] + np.arange(R)[None, :, None] / 10 + np.zeros(K)).astype(np.float32)
    builders.shard_folder(out, cfg, k, n, extra={"final_distance": distance})


def assert_in_sweep_order(r, cfg):
    """Row i of every merged array is setting i of the sweep."""
    S, R = len(grids.expand(cfg)), cfg["experiment"]["restarts"]
    assert r.overrides == grids.expand(cfg)
    np.testing.assert_array_equal(r.arrays["total_steps"], np.repeat(100 + np.arange(S)[:, None], R, axis=1))
    want = np.arange(S)[:, None] + np.arange(R)[None, :] / 10
    np.testing.assert_allclose(r.arrays["final_distance"][..., 0], want, rtol=1e-6)


def test_two_shards_whose_folder_names_sort_the_other_way(tmp_path):
    """Shard 0 in folder "b", shard 1 in folder "a": by name the order is 1, 0."""
    cfg = sweep_of(5)  # shard 0 holds settings 0, 2, 4; shard 1 settings 1, 3
    shard_folder(tmp_path / "b", cfg, 0, 2)
    shard_folder(tmp_path / "a", cfg, 1, 2)
    for given in ([tmp_path / "a", tmp_path / "b"], [tmp_path / "b", tmp_path / "a"]):
        merged, names = shards_mod.merge(given)
        assert names == ["0/2", "1/2"]
        (r,) = merged
        assert_in_sweep_order(r, cfg)


@pytest.mark.parametrize("naming", ["s{k}", "s{rev}", "{k}"], ids=["s_k", "s_reversed", "bare_k"])
def test_twelve_shards_whose_names_sort_lexically_in_another_order(tmp_path, naming):
    """12 shards of 14 settings (shards 0 and 1 hold two settings, the
    others one): "s10" and "s11" sort before "s2", and by the reversed
    names shard 11 comes first. Given sorted by name, reversed and shuffled."""
    cfg, n = sweep_of(14), 12
    paths = []
    for k in range(n):
        path = tmp_path / naming.format(k=k, rev=n - 1 - k)
        shard_folder(path, cfg, k, n)
        paths.append(path)
    by_name = sorted(paths, key=lambda p: p.name)
    assert by_name != paths  # the names' order is not the shards'
    shuffled = paths[:]
    random.Random(0).shuffle(shuffled)
    for given in (by_name, by_name[::-1], shuffled):
        merged, names = shards_mod.merge(given)
        assert names == [f"{k}/{n}" for k in range(n)]
        (r,) = merged
        assert_in_sweep_order(r, cfg)
        assert r.run_steps == 7 * 14 * 2


def test_a_merged_folder_holds_the_settings_in_the_sweeps_order(tmp_path):
    cfg, n = sweep_of(11), 10
    paths = [tmp_path / f"part-{k}" for k in range(n)]
    for k, path in enumerate(paths):
        shard_folder(path, cfg, k, n)
    out = tmp_path / "merged"
    given = sorted(paths, key=lambda p: p.name)[::-1]
    shards_mod.merge_into(out, given, ["dmarl_jax.sweep", "--merge"], REPORT)
    loaded = store.load(out)
    (r,) = folder.experiments_of(out, loaded)
    assert_in_sweep_order(r, cfg)
    np.testing.assert_array_equal(
        loaded["arrays"][f"{cfg['experiment']['name']}.total_steps"][:, 0], 100 + np.arange(11)
    )
    assert loaded["meta"]["shards"] == [f"{k}/{n}" for k in range(n)]
    # summary.csv: one row per setting, in the sweep's order (its alpha column follows the grid).
    rows = list(csv.DictReader(io.StringIO((out / "summary.csv").read_text())))
    alphas = [ov["agent.alpha"] for ov in grids.expand(cfg)]
    assert len(rows) == 11 and [float(row["agent.alpha"]) for row in rows] == pytest.approx(alphas)


@pytest.mark.parametrize(
    "parts",
    [
        [(0, 3), (2, 3)],  # the middle one missing
        [(0, 3), (2, 3), (2, 3)],  # one missing, one twice: three folders all the same
        [(1, 3), (2, 3)],  # the first missing
        [(0, 2), (1, 2), (1, 3)],  # two splits mixed
    ],
)
def test_merge_refuses_shards_that_are_not_each_of_one_split_once(tmp_path, parts):
    cfg = sweep_of(4)
    paths = []
    for j, (k, n) in enumerate(parts):
        shard_folder(tmp_path / f"f{j}", cfg, k, n)
        paths.append(tmp_path / f"f{j}")
    for given in itertools.islice(itertools.permutations(paths), 3):
        with pytest.raises(folder.FolderError, match="allowed: each of 0/N to N-1/N once"):
            shards_mod.merge(list(given))


def test_merge_refuses_a_shard_of_another_config_whatever_its_folders_name(tmp_path):
    cfg = sweep_of(3)
    other = C.with_overrides(cfg, {"agent.gamma": 0.5}, source="test")
    shard_folder(tmp_path / "z", cfg, 0, 2)
    shard_folder(tmp_path / "a", other, 1, 2)
    with pytest.raises(folder.FolderError, match="has another config than"):
        shards_mod.merge([tmp_path / "a", tmp_path / "z"])


def test_merge_refuses_shards_of_other_experiments_and_a_whole_sweep(tmp_path):
    cfg = sweep_of(3)
    renamed = C.with_overrides(cfg, {"experiment.name": "other"}, source="test")
    shard_folder(tmp_path / "z", cfg, 0, 2)
    shard_folder(tmp_path / "a", renamed, 1, 2)
    with pytest.raises(folder.FolderError, match="holds experiments"):
        shards_mod.merge([tmp_path / "a", tmp_path / "z"])
    shard_folder(tmp_path / "whole", cfg, 0, 1)
    meta = store.read_meta(tmp_path / "whole")
    del meta["shard"]
    files.atomic_write_text(tmp_path / "whole" / "meta.json", files.json_text(meta))
    with pytest.raises(folder.FolderError, match="holds a whole sweep"):
        shards_mod.merge([tmp_path / "whole", tmp_path / "z"])

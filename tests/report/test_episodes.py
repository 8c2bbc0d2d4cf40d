"""The per-episode table: every row against results.npz read with NumPy
alone, the swept values' types, and the CSV and parquet files read back by
the csv module, pandas and pyarrow."""

import csv
import json
import math
import sys

import numpy as np
import pytest
from builders import smoke, tiny

from dmarl_jax import config as C, sweep
from dmarl_jax.engine import folder, owned, store
from dmarl_jax.engine.execute import ExperimentResult
from dmarl_jax.engine.paths import PathError
from dmarl_jax.report import episodes, metrics
from dmarl_jax.report.episodes import EpisodeTableError


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A folder of two experiments: the smoke grid (4 settings over
    agent.alpha x reward.n, 2 restarts x 5 episodes) and an unswept one of
    2 restarts x 4 episodes."""
    base = tmp_path_factory.mktemp("episodes")
    grid, solo = base / "grid.toml", base / "solo.toml"
    grid.write_text(C.dumps(C.with_overrides(smoke(), {"experiment.restarts": 2})))
    solo.write_text(C.dumps(tiny({"experiment.name": "solo"})))
    out = base / "run"
    assert (
        sweep.main(["--config", str(grid), "--config", str(solo), "--out", str(out), "--quiet", "--devices", "1"]) == 0
    )
    return out


def raw(out):
    """results.npz and meta.json's experiments, read without the library."""
    with np.load(out / "results.npz") as z:
        arrays = {k: z[k] for k in z.files}
    return arrays, json.loads((out / "meta.json").read_text())["experiments"]


def same(a, b) -> bool:
    """Equal values, NaN equal to NaN."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def test_every_row_is_its_episode_in_results_npz(finished):
    table = episodes.episode_table(finished)
    arrays, exps = raw(finished)
    assert [e["name"] for e in exps] == ["smoke", "solo"] and len(exps[0]["settings"]) == 4
    per_episode = ["success", "steps", "final_distance", "returns", "start_distance"]
    assert all(arrays[f"{e['name']}.{k}"].ndim == 3 for e in exps for k in per_episode)
    assert list(table) == [
        "experiment",
        "setting",
        "agent.alpha",
        "reward.n",
        "restart",
        "episode",
        *per_episode,
        "episodes_to_convergence",
    ]
    n = sum(arrays[f"{e['name']}.steps"].size for e in exps)
    assert n == 4 * 2 * 5 + 2 * 4 and all(len(col) == n for col in table.values())
    assert table["setting"].dtype == table["restart"].dtype == table["episode"].dtype == np.int64
    assert table["agent.alpha"].dtype == np.float64 and table["success"].dtype == bool
    assert table["steps"].dtype == arrays["smoke.steps"].dtype
    i = 0
    for e in exps:
        name = e["name"]
        S, R, K = arrays[f"{name}.steps"].shape
        for s in range(S):
            for r in range(R):
                conv = metrics.episodes_to_convergence(arrays[f"{name}.success"][s, r], arrays[f"{name}.steps"][s, r])
                for k in range(K):
                    assert (table["experiment"][i], table["setting"][i]) == (name, s)
                    assert (table["restart"][i], table["episode"][i]) == (r, k)
                    for key in ("agent.alpha", "reward.n"):
                        assert same(float(table[key][i]), float(e["settings"][s].get(key, math.nan)))
                    for key in per_episode:
                        assert table[key][i] == arrays[f"{name}.{key}"][s, r, k], (i, key)
                    assert table["episodes_to_convergence"][i] == conv
                    i += 1
    assert i == n
    # The grid's settings differ in their swept values; the unswept experiment has none.
    assert len({(a, b) for a, b in zip(table["agent.alpha"][:40], table["reward.n"][:40])}) == 4
    assert np.isnan(table["agent.alpha"][40:]).all()


def test_every_input_gives_the_same_table(finished):
    want = episodes.episode_table(finished)
    for given in (str(finished), store.load(finished), folder.load_experiments(finished)):
        got = episodes.episode_table(given)
        assert list(got) == list(want)
        for k in want:
            assert got[k].dtype == want[k].dtype, k
            np.testing.assert_array_equal(got[k], want[k])
    one = episodes.episode_table(folder.load_experiments(finished)[1])
    assert set(one["experiment"]) == {"solo"} and "agent.alpha" not in one


def test_an_unfinished_folder_has_no_table(finished, tmp_path):
    with pytest.raises(store.IncompleteResultsError):
        episodes.episode_table(tmp_path)
    with pytest.raises(store.IncompleteResultsError):
        episodes.episode_table(store.load(tmp_path, allow_incomplete=True))


def result(overrides, success, steps=None, **arrays):
    cfg = C.validate({"experiment": {"name": "t", "restarts": success.shape[1], "episodes": success.shape[2]}})
    steps = np.where(success, 10, 400).astype(np.int32) if steps is None else steps
    return ExperimentResult(
        cfg=cfg,
        overrides=overrides,
        arrays={"success": success, "steps": steps, **arrays},
        compile_s=0.0,
        run_s=0.0,
        run_steps=0,
    )


def test_episodes_to_convergence_under_each_definition():
    K = 12
    s = np.zeros((2, 2, K), bool)
    s[0] = True  # both runs converge at once
    s[1, 0, 3:] = True  # one run from episode 3, the other never
    res = result([{"agent.alpha": 0.1}, {"agent.alpha": 0.2}], s)
    table = episodes.episode_table(res)
    conv = table["episodes_to_convergence"].reshape(2, 2, K)
    assert (conv[0] == 0).all() and (conv[1, 0] == 3).all() and (conv[1, 1] == metrics.NEVER).all()
    for name in metrics.DEFINITIONS:
        got = episodes.episode_table(res, definition=name)["episodes_to_convergence"].reshape(2, 2, K)
        np.testing.assert_array_equal(got[..., 0], metrics.episodes_to_convergence(s, res.arrays["steps"], name))
        assert (got == got[..., :1]).all()
    with pytest.raises(EpisodeTableError, match="allowed: sustained_success"):
        episodes.episode_table(res, definition="soon")


def test_swept_values_are_typed_by_column_and_missing_where_unset():
    s = np.ones((3, 1, 2), bool)
    res = result(
        [
            {
                "agent.alpha": 0.5,
                "observation.joint_bins": 4,
                "env.first_quadrant": True,
                "reward.kind": "continuous",
                "robot.links": [1.0, 2.0],
            },
            {
                "agent.alpha": 1,
                "observation.joint_bins": 8,
                "env.first_quadrant": False,
                "reward.kind": "sparse",
                "robot.links": [3.0],
            },
            {
                "agent.alpha": 0.25,
                "observation.joint_bins": 16,
                "env.first_quadrant": True,
                "reward.kind": "shaped",
                "robot.links": [2.0],
            },
        ],
        s,
    )
    t = episodes.episode_table(res)
    assert t["agent.alpha"].dtype == np.float64 and list(t["agent.alpha"][::2]) == [0.5, 1.0, 0.25]
    assert t["observation.joint_bins"].dtype == np.int64 and list(t["observation.joint_bins"][::2]) == [4, 8, 16]
    assert t["env.first_quadrant"].dtype == bool and list(t["env.first_quadrant"][::2]) == [True, False, True]
    assert t["reward.kind"].dtype.kind == "U" and list(t["reward.kind"][::2]) == ["continuous", "sparse", "shaped"]
    assert [json.loads(v) for v in t["robot.links"][::2]] == [[1.0, 2.0], [3.0], [2.0]]
    # A key some settings do not set: NaN (an int column turns float), "" in a str column.
    res = result([{"reward.n": 1, "reward.kind": "sparse"}, {"reward.n": 2, "agent.alpha": 0.1}, {}], s)
    t = episodes.episode_table(res)
    assert list(t)[2:5] == ["reward.n", "reward.kind", "agent.alpha"]
    assert t["reward.n"].dtype == np.float64 and list(t["reward.n"][::2][:2]) == [1.0, 2.0]
    assert np.isnan(t["reward.n"][4:]).all() and np.isnan(t["agent.alpha"][:2]).all()
    assert list(t["reward.kind"][::2]) == ["sparse", "", ""]


def test_results_without_per_episode_arrays_are_refused():
    s = np.ones((1, 2, 3), bool)
    bare = result([{}], s)
    del bare.arrays["steps"]
    with pytest.raises(EpisodeTableError, match="experiment t has no steps array"):
        episodes.episode_table(bare)
    with pytest.raises(EpisodeTableError, match=r"must both be \[2 settings"):
        episodes.episode_table(result([{}, {}], s))
    with pytest.raises(EpisodeTableError, match="expected a results folder"):
        episodes.episode_table(42)
    # Arrays of another shape (per run, traces) are not columns.
    t = episodes.episode_table(
        result([{}], s, total_steps=np.ones((1, 2), np.int32), trace_q=np.zeros((1, 2, 4, 5, 3), np.int32))
    )
    assert "total_steps" not in t and "trace_q" not in t and len(t["steps"]) == 6


# -- files ----------------------------------------------------------------------------


def test_csv_reads_back_with_the_csv_module(finished, tmp_path):
    table = episodes.episode_table(finished)
    path = episodes.write_episode_table(tmp_path / "episodes.csv", finished)
    # No temporary file left: the table, its folder's lock and ledger.
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["episodes.csv", ".lock", owned.LEDGER])
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        body = list(reader)
    assert header == list(table) and len(body) == len(table["steps"])
    for i, row in enumerate(body):
        for k, text in zip(header, row):
            col = table[k]
            if col.dtype == bool:
                assert text in ("True", "False") and (text == "True") == col[i], (i, k)
            elif col.dtype.kind in "iu":
                assert int(text) == col[i], (i, k)
            elif col.dtype.kind == "f":
                # Shortest round-trip text: read in the column's own precision, the same number.
                assert same(float(col.dtype.type(text)), float(col[i])), (i, k, text)
                if col.dtype == np.float32 and text != "nan":  # its shortest form: 9 digits at most
                    assert len(text.lstrip("-").split("e")[0].replace(".", "").strip("0")) <= 9, (i, k, text)
            else:
                assert text == col[i], (i, k)
    assert episodes.is_episode_table(path)
    assert path.read_text() == episodes.csv_text(table)


def test_csv_reads_back_with_pandas(finished, tmp_path):
    pd = pytest.importorskip("pandas")
    path = episodes.write_episode_table(tmp_path / "episodes.csv", finished)
    want = episodes.to_pandas(finished)
    got = pd.read_csv(path)
    assert list(got.columns) == list(want.columns) and len(got) == len(want)
    assert got["success"].dtype == bool and got["setting"].dtype == np.int64
    for k in want.columns:
        if want[k].dtype.kind == "f":
            np.testing.assert_array_equal(got[k].to_numpy().astype(want[k].dtype), want[k].to_numpy())
        else:
            assert (got[k].to_numpy() == want[k].to_numpy()).all(), k


def test_to_pandas_keeps_the_columns_and_dtypes(finished):
    pytest.importorskip("pandas")
    table = episodes.episode_table(finished)
    df = episodes.to_pandas(table)
    assert list(df.columns) == list(table) and len(df) == len(table["steps"])
    assert df["steps"].dtype == table["steps"].dtype and df["success"].dtype == bool
    assert df.groupby(["experiment", "setting"]).size().tolist() == [10, 10, 10, 10, 8]


def test_parquet_round_trip(finished, tmp_path):
    pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    table = episodes.episode_table(finished)
    path = episodes.write_episode_table(tmp_path / "episodes.parquet", table)
    back = pq.read_table(path)
    assert back.column_names == list(table)
    assert str(back.schema.field("steps").type) == "int32" and str(back.schema.field("success").type) == "bool"
    assert str(back.schema.field("returns").type) == "float"
    for k, col in table.items():
        got = back.column(k).to_numpy(zero_copy_only=False)
        assert got.dtype == col.dtype or col.dtype.kind == "U", k
        np.testing.assert_array_equal(got.astype(col.dtype), col)
    assert episodes.is_episode_table(path)
    # Written again: its own file is replaced.
    assert episodes.write_episode_table(path, table) == path and pq.read_table(path).num_rows == len(table["steps"])


def test_parquet_without_pyarrow_says_how_to_get_it(finished, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    with pytest.raises(EpisodeTableError, match="pip install pyarrow") as err:
        episodes.write_episode_table(tmp_path / "episodes.parquet", finished)
    assert len(str(err.value).splitlines()) == 1 and not (tmp_path / "episodes.parquet").exists()
    # CSV needs no pyarrow.
    assert episodes.write_episode_table(tmp_path / "episodes.csv", finished).is_file()


def test_to_pandas_without_pandas_says_how_to_get_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(EpisodeTableError, match="pip install pandas"):
        episodes.to_pandas({"setting": np.arange(3)})


def test_the_format_comes_from_the_suffix_or_is_named(tmp_path):
    assert episodes.table_format("a.csv") == "csv" and episodes.table_format("a.PARQUET") == "parquet"
    assert episodes.table_format("a.dat", "parquet") == "parquet" and episodes.table_format(None) == "csv"
    for path, fmt, match in [
        ("a.txt", None, "allowed suffixes: .csv, .parquet"),
        ("a", None, "a name without a suffix"),
        ("a.csv", "xlsx", "allowed: csv, parquet"),
        ("a.csv", "parquet", "a .csv name but the format asked is parquet"),
    ]:
        with pytest.raises(EpisodeTableError, match=match) as err:
            episodes.write_episode_table(tmp_path / path, {"setting": np.arange(2)}, format=fmt)
        assert len(str(err.value).splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_a_file_the_library_did_not_write_is_never_replaced(tmp_path):
    table = {
        "experiment": np.array(["t", "t"]),
        "setting": np.arange(2),
        "restart": np.zeros(2, int),
        "episode": np.arange(2),
        "success": np.ones(2, bool),
        "episodes_to_convergence": np.zeros(2, int),
    }
    mine = {
        "notes.csv": b"experiment,setting\nmine,1\n",
        "data.parquet": b"PAR1 not really",
        "plain.csv": b"\xff\xfe binary",
    }
    for name, data in mine.items():
        (tmp_path / name).write_bytes(data)
        assert not episodes.is_episode_table(tmp_path / name)
        with pytest.raises(owned.NotOwnedError, match="not a file dmarl_jax wrote") as err:
            episodes.write_episode_table(tmp_path / name, table)
        assert len(str(err.value).splitlines()) == 1 and (tmp_path / name).read_bytes() == data
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(PathError, match="it is a folder"):
        episodes.write_episode_table(tmp_path / "dir.csv", table)
    own = episodes.write_episode_table(tmp_path / "own.csv", table)
    table["success"][:] = False
    episodes.write_episode_table(own, table)
    assert own.read_text().splitlines()[1].split(",")[4] == "False"
    # A table of its own, by every mark it carries, but not one the ledger records: the user's.
    (tmp_path / "copy.csv").write_bytes(own.read_bytes())
    assert episodes.is_episode_table(tmp_path / "copy.csv")
    with pytest.raises(owned.NotOwnedError, match="copy.csv"):
        episodes.write_episode_table(tmp_path / "copy.csv", table)


def test_a_table_must_be_columns_of_one_length(tmp_path):
    with pytest.raises(EpisodeTableError, match="1-D columns of one length"):
        episodes.write_episode_table(tmp_path / "t.csv", {"a": np.arange(2), "b": np.arange(3)})
    assert not (tmp_path / "t.csv").exists()

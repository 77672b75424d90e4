"""Q-table files: save → load is identical; damaged or mismatched files fail with a clear QTableError."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from agent.decision.actions import ACTIONS
from agent.decision.features import FeatureBins
from agent.decision.qtable import QTable, QTableError


def _table() -> QTable:
    rng = np.random.default_rng(7)
    t = QTable(rng.normal(size=(270, 4)), bins=FeatureBins(center_edges=(0.2, 0.3)), alpha=0.6, gamma=0.4,
               provenance={"lessons": ["one-fire", "many-fires"], "episodes": 120, "seed": 7,
                           "scores": [1.2, 1.5]})
    t.epsilon.current = 0.25
    return t


def _rewrite(path, *, q=None, meta_edit=None, drop=None):
    """Write a hand-made npz beside a valid one, to build broken files."""
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    if q is not None:
        arrays["q"] = q
    if meta_edit is not None:
        meta = json.loads(str(arrays["meta"][()]))
        meta_edit(meta)
        arrays["meta"] = np.array(json.dumps(meta))
    if drop:
        arrays.pop(drop)
    np.savez(path, **arrays)


def test_save_load_is_identical(tmp_path):
    t = _table()
    path = t.save(tmp_path / "sub" / "table.npz")
    back = QTable.load(path)
    assert np.array_equal(back.values, t.values) and back.values.dtype == np.float64
    assert back.metadata() == t.metadata()
    assert back.bins == t.bins and back.provenance["episodes"] == 120 and back.epsilon.current == 0.25
    # Nothing but the table is left in the folder (the temp file was renamed into place).
    assert [p.name for p in path.parent.iterdir()] == ["table.npz"]
    assert QTable.load(path, expect_bins=t.bins).bins == t.bins


def test_save_replaces_an_existing_table(tmp_path):
    path = tmp_path / "t.npz"
    QTable.zeros().save(path)
    t = _table()
    t.save(path)
    assert np.array_equal(QTable.load(path).values, t.values)


def test_missing_file(tmp_path):
    with pytest.raises(QTableError, match="not found") as err:
        QTable.load(tmp_path / "nope.npz")
    assert "nope.npz" in str(err.value)


@pytest.mark.parametrize("content", [b"", b"hello, I am not a table", b"PK\x03\x04garbage"])
def test_garbage_file(tmp_path, content):
    path = tmp_path / "bad.npz"
    path.write_bytes(content)
    with pytest.raises(QTableError, match="bad.npz"):
        QTable.load(path)


def test_truncated_file(tmp_path):
    path = _table().save(tmp_path / "t.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(QTableError, match="damaged"):
        QTable.load(path)


def test_npz_of_something_else(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, weights=np.zeros(3))
    with pytest.raises(QTableError, match="not a firebrigade Q-table"):
        QTable.load(path)


@pytest.mark.parametrize(
    "q, message",
    [
        (np.zeros((315, 4)), "expected float64"),
        (np.zeros((270, 5)), "expected float64"),
        (np.zeros((270, 4), dtype=np.float32), "expected float64"),
        (np.full((270, 4), np.nan), "NaN"),
    ],
)
def test_bad_values(tmp_path, q, message):
    path = _table().save(tmp_path / "t.npz")
    _rewrite(path, q=q)
    with pytest.raises(QTableError, match=message):
        QTable.load(path)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda m: m.update(format_version=99), "unknown format version 99"),
        (lambda m: m.update(format="something"), "does not describe"),
        (lambda m: m.update(feature_definition="grid-free-edges/v0"), "feature definition"),
        (lambda m: m.update(feature_layout=[["free_edges", 5], ["volume", 7]]), "state layout"),
        (lambda m: m.update(actions=["a", "b", "c", "d"]), "actions"),
        (lambda m: m["bins"].update(volume_edges=[0.3, 0.2, 0.1, 0.05, 0.01]), "bad metadata"),
        (lambda m: m.pop("alpha"), "bad metadata"),
    ],
)
def test_mismatched_metadata(tmp_path, edit, message):
    path = _table().save(tmp_path / "t.npz")
    _rewrite(path, meta_edit=edit)
    with pytest.raises(QTableError, match=message) as err:
        QTable.load(path)
    assert "t.npz" in str(err.value)


def test_meta_not_json(tmp_path):
    path = _table().save(tmp_path / "t.npz")
    with np.load(path) as data:
        q = data["q"]
    buf = io.BytesIO()
    np.savez(buf, q=q, meta=np.array("{not json"))
    path.write_bytes(buf.getvalue())
    with pytest.raises(QTableError, match="not valid JSON"):
        QTable.load(path)


def test_missing_meta(tmp_path):
    path = _table().save(tmp_path / "t.npz")
    _rewrite(path, drop="meta")
    with pytest.raises(QTableError, match="need 'q' and 'meta'"):
        QTable.load(path)


def test_expected_bins_mismatch(tmp_path):
    path = _table().save(tmp_path / "t.npz")
    with pytest.raises(QTableError, match="differ from the expected"):
        QTable.load(path, expect_bins=FeatureBins.default())


def test_constructor_rejects_wrong_shape():
    with pytest.raises(ValueError, match="shape"):
        QTable(np.zeros((270, 3)))


def test_save_converts_numpy_provenance_and_refuses_unsaveable_tables(tmp_path):
    t = QTable.zeros(provenance={"seed": np.int64(3), "scores": np.array([1.5, 2.0])})
    back = QTable.load(t.save(tmp_path / "np.npz"))
    assert back.provenance == {"seed": 3, "scores": [1.5, 2.0]}
    good = tmp_path / "keep.npz"
    QTable.zeros().save(good)
    before = good.read_bytes()
    bad = QTable.zeros()
    bad.values[3, 1] = np.nan
    with pytest.raises(QTableError, match="NaN"):
        bad.save(good)
    nan_meta = QTable.zeros(provenance={"score": float("nan")})
    with pytest.raises(QTableError, match="not JSON"):
        nan_meta.save(good)
    assert good.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.npz", "np.npz"]  # no temp files left


def test_unvisited_state_takes_the_default_action_and_untried_actions_do_not_win():
    t = QTable.zeros()
    assert t.greedy(17) == t.default_action == ACTIONS.index("extinguish_nearest_to_civilian")
    # Only action 2 was tried in state 5 (a negative value): the untried zeros must not look better.
    t.values[5, 2] = -4.0
    t.visits[5, 2] = 3
    assert t.greedy(5) == 2
    # A visited entry whose value is exactly 0 is still known.
    t.visits[6, 3] = 1
    t.values[6, 0] = -1.0
    assert t.greedy(6) == 3
    assert list(t.greedy_actions()[[5, 6, 17]]) == [2, 3, t.default_action]


def test_visits_and_default_action_survive_save_load(tmp_path):
    t = QTable.zeros(default_action=3)
    t.visits[4, 1] = 7
    t.values[4, 1] = -2.0
    back = QTable.load(t.save(tmp_path / "v.npz"))
    assert back.default_action == 3 and back.visits[4, 1] == 7 and back.visits.sum() == 7
    assert back.greedy(200) == 3


def test_table_without_visit_counts_loads_with_zero_counts(tmp_path):
    path = _table().save(tmp_path / "old.npz")
    _rewrite(path, drop="visits")
    back = QTable.load(path)
    assert back.visits.shape == (270, 4) and not back.visits.any()


def test_negative_visit_counts_are_refused(tmp_path):
    path = _table().save(tmp_path / "bad.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["visits"] = -np.ones((270, 4), dtype=np.int64)
    np.savez(path, **arrays)
    with pytest.raises(QTableError, match="visit counts"):
        QTable.load(path)

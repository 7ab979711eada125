"""``compass.data.episodes``: rollout rows become episodes, appended to HDF5 and read back validated."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from compass.data.episodes import (
    SCHEMA_VERSION,
    DatasetError,
    EpisodeBuffers,
    EpisodeWriter,
    read_validated,
    stack_episode,
)

FIELDS = {"obs": ((2,), np.float32), "image": ((3, 4), np.uint8), "done": ((), np.bool_)}
ATTRS = {"config": "{}", "scene": "office"}


def _episode(length: int, start: int = 0) -> dict[str, np.ndarray]:
    """``length`` steps whose values count up from ``start`` (so every row is recognisable)."""
    steps = np.arange(start, start + length)
    done = np.zeros(length, dtype=bool)
    done[-1] = True
    return {
        "obs": np.stack([steps, -steps], 1).astype(np.float32),
        "image": np.broadcast_to(steps[:, None, None], (length, 3, 4)).astype(np.uint8),
        "done": done,
    }


def _write(path, *lengths: int, config_hash: str = "abc") -> None:
    writer = EpisodeWriter(path, FIELDS, ATTRS, config_hash)
    start = int(writer.file.attrs["frames"])
    for n in lengths:
        writer.append(_episode(n, start))
        start += n
    writer.close()


def test_appended_episodes_read_back_in_order_with_their_counters(tmp_path):
    path = tmp_path / "d.h5"
    _write(path, 3, 2)
    arrays, attrs = read_validated(path, FIELDS, None)
    assert int(attrs["episodes"]) == 2 and int(attrs["frames"]) == 3 + 2
    assert attrs["schema_version"] == SCHEMA_VERSION and attrs["scene"] == "office"
    np.testing.assert_array_equal(arrays["obs"][:, 0], [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(arrays["obs"][:, 1], [0, -1, -2, -3, -4])
    assert arrays["image"].shape == (5, 3, 4) and arrays["image"].dtype == np.uint8
    np.testing.assert_array_equal(arrays["image"][:, 2, 3], [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(arrays["done"], [False, False, True, False, True])
    only, _ = read_validated(path, FIELDS, ("done",))
    assert list(only) == ["done"]


def test_a_resumed_writer_appends_after_the_episodes_already_there(tmp_path):
    path = tmp_path / "d.h5"
    _write(path, 3)
    writer = EpisodeWriter(path, FIELDS, ATTRS, "abc")
    assert writer.episodes == 1
    writer.close()
    _write(path, 4)
    arrays, attrs = read_validated(path, FIELDS, None)
    assert (int(attrs["episodes"]), int(attrs["frames"])) == (2, 7)
    np.testing.assert_array_equal(arrays["obs"][:, 0], np.arange(7))


def test_a_killed_append_leaves_the_complete_episodes_and_is_cut_on_resume(tmp_path):
    path = tmp_path / "d.h5"
    _write(path, 3)
    writer = EpisodeWriter(path, FIELDS, ATTRS, "abc")
    bad = _episode(2, 3)
    bad["image"] = np.zeros((2, 4, 3), np.uint8)  # a wrong row shape: writing it fails midway
    with pytest.raises((TypeError, ValueError)):
        writer.append(bad)
    writer.close()
    with h5py.File(path, "r") as f:
        assert f["obs"].shape[0] == 5  # "obs" was written before "image" failed ...
        assert int(f.attrs["frames"]) == 3 and int(f.attrs["episodes"]) == 1  # ... the counters not
    arrays, _ = read_validated(path, FIELDS, None)
    assert len(arrays["obs"]) == 3  # readers see the complete episodes only
    EpisodeWriter(path, FIELDS, ATTRS, "abc").close()  # resuming cuts the partial tail
    with h5py.File(path, "r") as f:
        assert all(f[name].shape[0] == 3 for name in FIELDS)


def test_resuming_refuses_another_config_or_another_schema(tmp_path):
    path = tmp_path / "d.h5"
    _write(path, 2)
    with pytest.raises(DatasetError, match="different config"):
        EpisodeWriter(path, FIELDS, ATTRS, "xyz")
    wider = {**FIELDS, "obs": ((3,), np.float32)}
    with pytest.raises(DatasetError, match="field 'obs' missing or of another shape"):
        EpisodeWriter(path, wider, ATTRS, "abc")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x00" * 64)
    with pytest.raises(DatasetError, match="not a readable HDF5 file"):
        EpisodeWriter(junk, FIELDS, ATTRS, "abc")


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ({**FIELDS, "obs": ((2,), np.float64)}, r"dataset 'obs' is float32\[2\], expected float64\[2\]"),
        (
            {**FIELDS, "image": ((4, 3), np.uint8)},
            r"dataset 'image' is uint8\[3, 4\], expected uint8\[4, 3\]",
        ),
        ({**FIELDS, "speed": ((3,), np.float32)}, "missing dataset 'speed'"),
    ],
)
def test_reading_rejects_a_wrong_shape_dtype_or_missing_dataset(tmp_path, spec, message):
    path = tmp_path / "d.h5"
    _write(path, 2)
    with pytest.raises(DatasetError, match=message):
        read_validated(path, spec, None)


def test_reading_rejects_unknown_names_missing_attributes_and_short_datasets(tmp_path):
    path = tmp_path / "d.h5"
    _write(path, 2)
    with pytest.raises(DatasetError, match="unknown field 'speed'"):
        read_validated(path, FIELDS, ("speed",))
    with h5py.File(path, "a") as f:
        f.attrs["frames"] = 9  # more rows than the datasets hold
    with pytest.raises(DatasetError, match="dataset 'obs' has 2 rows, attributes say 9"):
        read_validated(path, FIELDS, None)
    with h5py.File(path, "a") as f:
        del f.attrs["config"]
    with pytest.raises(DatasetError, match="missing attribute 'config'"):
        read_validated(path, FIELDS, None)
    with pytest.raises(DatasetError, match="file not found"):
        read_validated(tmp_path / "none.h5", FIELDS, None)


def test_buffers_hand_each_env_its_own_rows_as_one_episode() -> None:
    buffers = EpisodeBuffers(2)
    for t in range(3):  # env 0 and env 1 see (10 t, 20 t) and (10 t + 1, 20 t + 1)
        step = {"obs": np.array([[10 * t, 20 * t], [10 * t + 1, 20 * t + 1]], np.float32)}
        buffers.append(step)
        step["obs"][:] = -1  # the buffers hold copies, not views of the batch
    rows = buffers.pop(1)
    assert [r["obs"].tolist() for r in rows] == [[1, 1], [11, 21], [21, 41]]
    assert buffers.pop(1) == []  # popped: env 1 starts again
    ep = stack_episode(buffers.pop(0), 7, success=True, route_kind=np.uint8(1))
    assert ep["obs"].tolist() == [[0, 0], [10, 20], [20, 40]]
    assert ep["episode"].tolist() == [7, 7, 7] and ep["episode"].dtype == np.int32
    assert ep["first"].tolist() == [True, False, False]
    assert ep["done"].tolist() == [False, False, True]
    assert ep["success"].tolist() == [True] * 3 and ep["route_kind"].dtype == np.uint8

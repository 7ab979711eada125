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
    segments_dir,
    stack_episode,
)

FIELDS = {
    "obs": ((2,), np.float32),
    "image": ((3, 4), np.uint8),
    "done": ((), np.bool_),
    "episode": ((), np.int32),
}
ATTRS = {"config": "{}", "scene": "office"}


def _episode(length: int, start: int = 0, index: int = 0) -> dict[str, np.ndarray]:
    """``length`` steps whose values count up from ``start`` (so every row is recognisable)."""
    steps = np.arange(start, start + length)
    done = np.zeros(length, dtype=bool)
    done[-1] = True
    return {
        "obs": np.stack([steps, -steps], 1).astype(np.float32),
        "image": np.broadcast_to(steps[:, None, None], (length, 3, 4)).astype(np.uint8),
        "done": done,
        "episode": np.full(length, index, np.int32),
    }


def _write(path, *lengths: int, config_hash: str = "abc") -> None:
    writer = EpisodeWriter(path, FIELDS, ATTRS, config_hash)
    start = len(read_validated(path, FIELDS, ("done",))[0]["done"]) if writer.episodes else 0
    for n in lengths:
        writer.append(_episode(n, start, writer.episodes))
        start += n
    writer.close()


def _write_single(path, *lengths: int, frames: int | None = None) -> None:
    """A dataset as earlier versions wrote it: one file, rows appended, counters as attributes."""
    episodes = [_episode(n, sum(lengths[:k]), k) for k, n in enumerate(lengths)]
    with h5py.File(path, "w") as f:
        for name, (shape, dtype) in FIELDS.items():
            rows = np.concatenate([e[name] for e in episodes]).astype(dtype)
            gzip = "gzip" if len(shape) >= 2 else None
            f.create_dataset(name, data=rows, maxshape=(None, *shape), chunks=(2, *shape), compression=gzip)
        f.attrs.update({**ATTRS, "schema_version": SCHEMA_VERSION, "config_hash": "abc"})
        f.attrs["episodes"], f.attrs["frames"] = len(lengths), frames if frames is not None else sum(lengths)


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
    assert sorted(p.name for p in segments_dir(path).iterdir()) == ["000000.h5", "000001.h5"]
    with h5py.File(path, "r") as f:  # the closed head reads as one dataset, for plain h5py users
        np.testing.assert_array_equal(f["obs"][:, 0], [0, 1, 2, 3, 4])
        assert int(f.attrs["episodes"]) == 2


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


def test_committed_episodes_are_never_opened_for_writing_again(tmp_path):
    path = tmp_path / "d.h5"
    writer = EpisodeWriter(path, FIELDS, ATTRS, "abc")
    writer.append(_episode(3, 0, 0))
    first = segments_dir(path) / "000000.h5"
    before = (first.stat().st_mtime_ns, first.read_bytes())
    bad = _episode(2, 3, 1)
    bad["image"] = np.zeros((2, 4, 3), np.uint8)  # a wrong row shape: writing it fails midway
    with pytest.raises((TypeError, ValueError)):
        writer.append(bad)
    writer.append(_episode(2, 3, 1))  # the writer goes on after a failed episode
    assert (first.stat().st_mtime_ns, first.read_bytes()) == before
    # no close(): as after a kill, the head is stale, and the segments are what counts
    arrays, attrs = read_validated(path, FIELDS, None)
    assert int(attrs["episodes"]) == 2 and len(arrays["obs"]) == 5
    (segments_dir(path) / ".tmp-999.h5").write_bytes(b"half an episode")  # what a kill leaves
    resumed = EpisodeWriter(path, FIELDS, ATTRS, "abc")
    assert resumed.episodes == 2 and not list(segments_dir(path).glob(".tmp-*"))
    resumed.close()


def test_resuming_refuses_another_config_or_another_schema(tmp_path):
    path = tmp_path / "d.h5"
    _write(path, 2)
    with pytest.raises(DatasetError, match="different config"):
        EpisodeWriter(path, FIELDS, ATTRS, "xyz")
    wider = {**FIELDS, "obs": ((3,), np.float32)}
    with pytest.raises(DatasetError, match="its fields differ"):
        EpisodeWriter(path, wider, ATTRS, "abc")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x00" * 64)
    with pytest.raises(DatasetError, match="not a readable HDF5 file"):
        EpisodeWriter(junk, FIELDS, ATTRS, "abc")


@pytest.mark.parametrize("layout", ["segments", "single"])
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
def test_reading_rejects_a_wrong_shape_dtype_or_missing_dataset(tmp_path, spec, message, layout):
    path = tmp_path / "d.h5"
    _write(path, 2) if layout == "segments" else _write_single(path, 2)
    with pytest.raises(DatasetError, match=message):
        read_validated(path, spec, None)


def test_reading_rejects_unknown_names_missing_attributes_and_short_datasets(tmp_path):
    path = tmp_path / "d.h5"
    _write_single(path, 2, frames=9)  # more rows than the datasets hold
    with pytest.raises(DatasetError, match="unknown field 'speed'"):
        read_validated(path, FIELDS, ("speed",))
    with pytest.raises(DatasetError, match="dataset 'obs' has 2 rows, attributes say 9"):
        read_validated(path, FIELDS, None)
    with h5py.File(path, "a") as f:
        del f.attrs["config"]
    with pytest.raises(DatasetError, match="missing attribute 'config'"):
        read_validated(path, FIELDS, None)
    with pytest.raises(DatasetError, match="file not found"):
        read_validated(tmp_path / "none.h5", FIELDS, None)


def test_single_files_of_earlier_versions_load_and_resume_as_segments(tmp_path):
    path = tmp_path / "d.h5"
    _write_single(path, 3, 2)
    arrays, attrs = read_validated(path, FIELDS, None)
    assert int(attrs["episodes"]) == 2 and len(arrays["obs"]) == 5
    writer = EpisodeWriter(path, FIELDS, ATTRS, "abc")  # resuming converts it
    assert writer.episodes == 2
    writer.append(_episode(1, 5, 2))
    writer.close()
    again, attrs = read_validated(path, FIELDS, None)
    assert int(attrs["episodes"]) == 3 and attrs["layout"] == "segments"
    np.testing.assert_array_equal(again["obs"][:, 0], np.arange(6))


def _spoil(path, offset: int = 4000) -> None:
    """Overwrite bytes in the middle of a file, as a kill during a rewrite of a chunk leaves it."""
    data = bytearray(path.read_bytes())
    data[offset : offset + 64] = b"\xff" * 64
    path.write_bytes(bytes(data))


def test_a_damaged_segment_is_named_and_the_rest_loads_when_asked(tmp_path, capsys):
    path = tmp_path / "d.h5"
    _write(path, 3, 2, 4)
    (segments_dir(path) / "000001.h5").write_bytes(b"truncated")
    with pytest.raises(DatasetError, match=r"000001.h5: unreadable .*resume the recording.*salvage=True"):
        read_validated(path, FIELDS, None)
    arrays, attrs = read_validated(path, FIELDS, None, salvage=True)
    assert int(attrs["episodes"]) == 2 and len(arrays["obs"]) == 3 + 4
    assert "dropped 000001.h5" in capsys.readouterr().err
    warnings: list[str] = []
    writer = EpisodeWriter(path, FIELDS, ATTRS, "abc", warn=warnings.append)  # resume: set aside
    assert writer.episodes == 2 and "set aside 1 damaged episode(s) (000001.h5" in warnings[0]
    writer.close()
    assert (segments_dir(path) / "000001.h5.bad").exists()
    assert len(read_validated(path, FIELDS, None)[0]["obs"]) == 7  # whole again, without it


def test_a_missing_or_foreign_segment_is_named(tmp_path):
    path = tmp_path / "d.h5"
    _write(path, 3, 2, 4)
    (segments_dir(path) / "000001.h5").unlink()
    with pytest.raises(DatasetError, match=r"segment 000001.h5 missing; load with salvage=True"):
        read_validated(path, FIELDS, None)
    assert len(read_validated(path, FIELDS, None, salvage=True)[0]["obs"]) == 7
    other = tmp_path / "o.h5"
    _write(other, 2, config_hash="xyz")
    (segments_dir(other) / "000000.h5").replace(segments_dir(path) / "000001.h5")
    with pytest.raises(DatasetError, match=r"000001.h5: from another config"):
        read_validated(path, FIELDS, None)


def test_a_damaged_single_file_keeps_its_intact_episodes(tmp_path, capsys):
    path = tmp_path / "d.h5"
    lengths = (3, 2, 4, 3)
    _write_single(path, *lengths)
    with h5py.File(path, "a") as f:  # break the image chunk holding rows 4-5 (episodes 1 and 2)
        f["image"].id.write_direct_chunk((4, 0, 0), b"\x00not-a-gzip-stream")
    with pytest.raises(DatasetError, match="dataset 'image' is unreadable.*rerun the command"):
        read_validated(path, FIELDS, None)
    capsys.readouterr()
    arrays, attrs = read_validated(path, FIELDS, None, salvage=True)
    assert int(attrs["episodes"]) == 2 and len(arrays["obs"]) == 3 + 3
    np.testing.assert_array_equal(arrays["obs"][:, 0], [0, 1, 2, 9, 10, 11])
    assert "2 of 4 episode(s) with unreadable data (episodes 1, 2)" in capsys.readouterr().err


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

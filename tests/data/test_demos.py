"""``compass.data.demos``: recording teacher demonstrations and loading them validated."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from compass.data.demos import _fields, load_demos, record_demos
from compass.data.episodes import DatasetError, EpisodeWriter, copy_dataset
from tests.conftest import RECORD


def test_demos_schema_and_content(tiny_demos):
    arrays, attrs = load_demos(tiny_demos)
    assert int(attrs["episodes"]) == 4 and len(arrays["action"]) == int(attrs["frames"])
    assert arrays["rgb"].shape[1:] == (32, 48, 3) and arrays["rgb"].dtype == np.uint8
    assert attrs["scene"] == "office" and attrs["embodiment"] == "carter"
    # episodes are contiguous, flagged, and all succeeded (failures are dropped by default)
    ep = arrays["episode"]
    assert np.all(np.diff(ep) >= 0) and arrays["first"].sum() == 4 and arrays["done"].sum() == 4
    assert arrays["success"].all()
    # labels are the teacher's clean action, within Carter's limits, vy = 0
    assert np.all(arrays["action"][:, 1] == 0) and np.all(np.abs(arrays["action"][:, 0]) <= 2.0)


def test_recording_resumes_and_keeps_what_was_written(tmp_path, tiny_demos):
    out = tmp_path / "d.h5"
    copy_dataset(tiny_demos, out)  # RECORD's 4 episodes, as a first record_demos(RECORD, out) writes
    first, _ = load_demos(out, ("action", "episode"))
    record_demos(dataclasses.replace(RECORD, episodes=6), out)
    both, attrs = load_demos(out, ("action", "episode"))
    assert int(attrs["episodes"]) == 6 and len(np.unique(both["episode"])) == 6
    assert np.array_equal(both["action"][: len(first["action"])], first["action"])
    with pytest.raises(DatasetError, match="different config"):
        record_demos(dataclasses.replace(RECORD, scene="warehouse_multi_rack"), out)


def test_bad_dataset_files_get_clear_errors(tmp_path, tiny_demos):
    with pytest.raises(DatasetError, match="file not found"):
        load_demos(tmp_path / "missing.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not an hdf5 file at all")
    with pytest.raises(DatasetError, match="not a readable HDF5 file"):
        load_demos(junk)
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(tiny_demos.read_bytes()[: tiny_demos.stat().st_size // 3])
    with pytest.raises(DatasetError):
        load_demos(truncated)
    wrong = tmp_path / "wrong.h5"
    wrong.write_bytes(tiny_demos.read_bytes())  # a copy of the head reads the same segments
    with h5py.File(wrong, "a") as f:
        fields = json.loads(f.attrs["fields"])
        f.attrs["fields"] = json.dumps({**fields, "action": [[2], fields["action"][1]]})
    with pytest.raises(DatasetError, match=r"dataset 'action' is float32\[2\], expected float32\[3\]"):
        load_demos(wrong)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.create_dataset("x", data=np.zeros(3))
    with pytest.raises(DatasetError, match="schema_version"):
        load_demos(other)


def test_shards_split_the_episodes_and_load_as_one_dataset(tmp_path, tiny_demos):
    cfg = dataclasses.replace(RECORD, episodes=5, shards=2)
    a, b = cfg.shard(0), cfg.shard(1)
    assert (a.episodes, b.episodes) == (3, 2) and a.shards == b.shards == 1
    assert a.seed == RECORD.seed and b.seed != a.seed and a.config_hash != b.config_hash
    with pytest.raises(ValueError, match="shards"):
        dataclasses.replace(RECORD, episodes=2, shards=3)
    folder = tmp_path / "shards"
    folder.mkdir()
    copy_dataset(tiny_demos, folder / "shard_0.h5")
    copy_dataset(tiny_demos, folder / "shard_1.h5")
    one, one_attrs = load_demos(tiny_demos)
    both, attrs = load_demos(folder)
    n, eps = int(one_attrs["frames"]), int(one_attrs["episodes"])
    assert int(attrs["episodes"]) == 2 * eps and int(attrs["frames"]) == 2 * n and int(attrs["shards"]) == 2
    assert np.array_equal(both["rgb"][n:], one["rgb"]) and np.array_equal(both["action"][:n], one["action"])
    assert np.array_equal(both["episode"][n:], one["episode"] + eps)  # ids follow on
    assert len(np.unique(both["episode"])) == 2 * eps
    with pytest.raises(DatasetError, match="no demonstration files"):
        load_demos(tmp_path)  # a folder without *.h5 (the shards are one level down)


REPRO = Path(__file__).resolve().parents[3] / "shared" / "repro" / "demos_killed_mid_write.h5"


@pytest.mark.skipif(not REPRO.is_file(), reason="shared/repro is not beside the checkout")
def test_the_killed_mid_write_reproducer_keeps_its_intact_episodes(tmp_path, capsys):
    """The file a SIGKILL left with a damaged rgb chunk: refused in one line, salvaged when asked or resumed."""
    with pytest.raises(
        DatasetError, match=r"dataset 'rgb' is unreadable .*rerun the command that recorded it"
    ):
        load_demos(REPRO)
    arrays, attrs = load_demos(REPRO, salvage=True)
    assert int(attrs["episodes"]) == 10 and len(np.unique(arrays["episode"])) == 10
    assert "dropped 1 of 11 episode(s) with unreadable data (episodes 10)" in capsys.readouterr().err
    copy = tmp_path / "d.h5"
    shutil.copyfile(REPRO, copy)
    with h5py.File(REPRO, "r") as f:
        recorded = dict(f.attrs)
    h, w = arrays["rgb"].shape[1:3]
    warnings: list[str] = []
    writer = EpisodeWriter(copy, _fields(h, w), {}, str(recorded["config_hash"]), warn=warnings.append)
    assert writer.episodes == 10 and "converted to segments; dropped 1 of 11" in warnings[0]
    writer.close()
    again, _ = load_demos(copy)  # whole again, and the same intact episodes
    for name in ("rgb", "action", "episode"):
        np.testing.assert_array_equal(again[name], arrays[name])
    with pytest.raises(DatasetError, match="recorded with a different config; use a new --out or --force"):
        record_demos(dataclasses.replace(RECORD, episodes=12), copy)  # today's config is another

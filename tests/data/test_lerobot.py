"""LeRobot v3.0 export: read back by LeRobot's own reader (separate venv) and by lerobot-doctor."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest

from compass.config import ConfigError
from compass.data import lerobot
from compass.data.demos import _fields, load_demos
from compass.data.episodes import DatasetError, EpisodeWriter, copy_dataset, episode_bounds
from compass.data.lerobot import ExportError, export_lerobot, import_lerobot, task_string
from compass.data.specialists import load_specialist_data
from compass.policies.runs import latest_checkpoint
from compass.sim.bodies import physical_features
from compass.sim.embodiments import get_embodiment
from compass.train.distill import train_distill
from tests.conftest import TINY_DISTILL

ROOT = Path(__file__).resolve().parents[2]
READER_DIR = Path(__file__).parent / "lerobot_reader"
READER_PY = ROOT / ".venv-lerobot" / "bin" / "python"


def _reader_python() -> Path:
    """The reader venv's interpreter; in CI (``CI`` set) its absence fails the test, never skips it."""
    if not READER_PY.exists():
        if os.environ.get("CI"):
            pytest.fail(f"{READER_PY} is missing: CI must build it (make reader-venv)")
        pytest.skip("the LeRobot reader venv is not built (make reader-venv)")
    return READER_PY


@pytest.fixture(scope="module")
def exported(tiny_demos: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``tiny_demos`` exported with small files, so that episodes span several data/video files."""
    out = tmp_path_factory.mktemp("lerobot") / "ds"
    summary = export_lerobot(tiny_demos, out, frames_per_file=150)
    assert summary.files >= 2
    return out


def _read(root: Path, picks: list[int], tmp_path: Path) -> dict:
    """What LeRobot's reader sees in ``root`` (frames ``picks``), run in the reader venv, offline."""
    env = {
        **os.environ,
        "HF_HUB_OFFLINE": "1",
        "HF_DATASETS_OFFLINE": "1",
        "HF_HOME": str(tmp_path / "hf"),
        "PYTHONPATH": str(READER_DIR / "standin"),
    }
    run = subprocess.run(
        [str(_reader_python()), str(READER_DIR / "read_dataset.py"), str(root), *map(str, picks)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(run.stdout.strip().splitlines()[-1])


def _doctor(root: Path) -> dict:
    """lerobot-doctor's report on ``root`` (in the project's venv), after it exited 0 with ``--ci``."""
    doctor = Path(sys.executable).parent / "lerobot-doctor"
    run = subprocess.run([str(doctor), "check", str(root), "--ci"], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout[-3000:]
    report = json.loads(run.stdout[: run.stdout.rindex("}") + 1])
    assert report["codebase_version"] == "v3.0" and report["summary"]["FAIL"] == 0
    return {c["name"]: c["severity"] for c in report["checks"]}


def test_lerobot_reader_loads_the_export(exported: Path, tiny_demos: Path, tmp_path: Path) -> None:
    arrays, attrs = load_demos(tiny_demos)
    frames = len(arrays["episode"])
    starts = np.flatnonzero(np.r_[True, np.diff(arrays["episode"]) != 0])
    picks = [0, int(starts[-1]), int(starts[-1]) + 7, frames - 1]
    seen = _read(exported, picks, tmp_path)
    assert seen["video_backend"] == "torchcodec"
    assert seen["num_episodes"] == attrs["episodes"] == len(starts)
    assert seen["num_frames"] == frames
    assert seen["fps"] == 10 and seen["robot_type"] == "carter"
    features = seen["features"]
    assert features["observation.images.front"] == {"dtype": "video", "shape": [32, 48, 3]}
    assert features["action"] == {"dtype": "float32", "shape": [3]}
    assert features["observation.route"]["shape"] == [40]
    np.testing.assert_array_equal(np.asarray(seen["actions"], np.float32), arrays["action"])
    episode_of = np.searchsorted(starts, picks, side="right") - 1
    assert seen["episode_index"] == episode_of.tolist()
    for k, i in enumerate(picks):
        decoded = np.asarray(seen["frames"][k]).transpose(1, 2, 0)
        err = np.abs(decoded - arrays["rgb"][i].astype(np.float64)).mean()
        assert err < 6.0, f"frame {i}: mean abs error {err:.1f} of 255 against the recorded RGB"
        np.testing.assert_allclose(seen["state"][k], arrays["speed"][i], rtol=0, atol=1e-6)
        kind = bool(arrays["route_kind"][starts[episode_of[k]]])
        assert seen["tasks"][k] == task_string("carter", "replanned", kind)
    carter = physical_features(get_embodiment("carter"))
    np.testing.assert_allclose(seen["embodiment"][0], carter, atol=1e-6)


def test_lerobot_doctor_passes_the_export(exported: Path) -> None:
    names = _doctor(exported)
    for check in ("Metadata & Format Compliance", "Temporal Consistency", "Video Integrity"):
        assert names[check] == "PASS", (check, names)


def test_index_columns_follow_on_across_files(exported: Path, tiny_demos: Path) -> None:
    arrays, _ = load_demos(tiny_demos, ("episode",))
    files = sorted((exported / "data").glob("chunk-*/file-*.parquet"))
    assert len(files) >= 2
    rows = [pq.read_table(f).to_pydict() for f in files]
    index = np.concatenate([r["index"] for r in rows])
    np.testing.assert_array_equal(index, np.arange(len(arrays["episode"])))
    np.testing.assert_array_equal(np.concatenate([r["episode_index"] for r in rows]), arrays["episode"])
    episodes = pq.read_table(exported / lerobot.EPISODES_PATH).to_pydict()
    assert episodes["dataset_to_index"][-1] == len(index)
    assert all(
        a == b for a, b in zip(episodes["dataset_from_index"][1:], episodes["dataset_to_index"], strict=False)
    )


def test_specialist_rollout_round_trip(tiny_specialist_data: Path, tmp_path: Path) -> None:
    """Specialist rollout -> LeRobot (read by LeRobot and the doctor) -> HDF5, equal; distill trains on it."""
    src = tiny_specialist_data / "h1.h5"
    arrays, attrs = load_specialist_data(src)
    summary = export_lerobot(src, tmp_path / "ds", frames_per_file=40)
    assert summary.kind == "specialist" and summary.files >= 2
    seen = _read(tmp_path / "ds", [0, len(arrays["action"]) - 1], tmp_path)
    assert seen["num_frames"] == len(arrays["action"]) and seen["num_episodes"] == attrs["episodes"]
    assert seen["robot_type"] == "h1" and "observation.images.front" not in seen["features"]
    assert seen["features"]["observation.latent"]["shape"] == [arrays["p_hat"].shape[1]]
    np.testing.assert_array_equal(np.asarray(seen["actions"], np.float32), arrays["action"])
    np.testing.assert_array_equal(np.asarray(seen["latent"][1], np.float32), arrays["p_hat"][-1])
    assert _doctor(tmp_path / "ds")["Temporal Consistency"] == "PASS"

    back = import_lerobot(tmp_path / "ds", tmp_path / "data" / "h1.h5")
    again, again_attrs = load_specialist_data(back)
    assert again.keys() == arrays.keys()
    for key in arrays:
        np.testing.assert_array_equal(again[key], arrays[key], err_msg=key)
    for key in ("embodiment", "scene", "seed", "specialist", "config", "config_hash", "episodes", "frames"):
        assert again_attrs[key] == attrs[key], key
    run = train_distill(tmp_path / "data", tmp_path / "gen", TINY_DISTILL, show_progress=False)
    assert (latest_checkpoint(run) / "meta.json").is_file()


def test_bad_input_is_refused_in_one_line(exported: Path, tiny_demos: Path, tmp_path: Path) -> None:
    with pytest.raises(ExportError, match="holds a LeRobot dataset already; use another --out or --force"):
        export_lerobot(tiny_demos, exported)
    with pytest.raises(DatasetError, match="file not found"):
        export_lerobot(tmp_path / "none.h5", tmp_path / "out")
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5")
    with pytest.raises(DatasetError, match="not a readable HDF5 file"):
        export_lerobot(text, tmp_path / "out")
    broken = tmp_path / "broken.h5"  # episode 1's last row lost its 'done' flag
    arrays, attrs = load_demos(tiny_demos)
    arrays["done"][np.flatnonzero(arrays["done"])[1]] = False
    h, w = arrays["rgb"].shape[1:3]
    writer = EpisodeWriter(broken, _fields(h, w), {"embodiment": "carter", "config": "{}"}, "x")
    for a, b in episode_bounds(arrays["episode"]):
        writer.append({k: v[a:b] for k, v in arrays.items()})
    writer.close()
    with pytest.raises(ExportError, match="episode 1 has mismatched lengths"):
        export_lerobot(broken, tmp_path / "out")
    robotless = tmp_path / "robotless.h5"
    copy_dataset(tiny_demos, robotless)
    with h5py.File(robotless, "a") as f:
        f.attrs["embodiment"] = "no_such_robot"
    with pytest.raises(ConfigError, match="unknown embodiment 'no_such_robot'"):
        export_lerobot(robotless, tmp_path / "out")
    with pytest.raises(ExportError, match="only those import"):
        import_lerobot(exported, tmp_path / "back.h5")
    with pytest.raises(ExportError, match="not a LeRobot dataset"):
        import_lerobot(tmp_path, tmp_path / "back.h5")
    assert not (tmp_path / "out").exists() and not (tmp_path / "back.h5").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".") or p.name.startswith("back")]


def test_a_killed_export_leaves_no_dataset(
    tiny_demos: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "ds"
    calls = []

    def dies(self: object, rgb: np.ndarray) -> None:
        calls.append(len(rgb))
        if len(calls) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(lerobot._VideoWriter, "write", dies)
    with pytest.raises(KeyboardInterrupt):
        export_lerobot(tiny_demos, out)
    assert not out.exists() and list(tmp_path.iterdir()) == []
    stale = tmp_path / ".ds.partial-1"  # what a SIGKILL leaves: hidden, and removed by the next export
    (stale / "meta").mkdir(parents=True)
    monkeypatch.undo()
    export_lerobot(tiny_demos, out)
    assert (out / "meta" / "info.json").is_file() and not stale.exists()


def test_force_replaces_a_previous_export(exported: Path, tiny_demos: Path, tmp_path: Path) -> None:
    copy = tmp_path / "ds"
    shutil.copytree(exported, copy)
    (copy / "leftover.txt").write_text("x")
    export_lerobot(tiny_demos, copy, force=True)
    assert not (copy / "leftover.txt").exists()
    assert json.loads((copy / "meta" / "info.json").read_text())["total_episodes"] == 4

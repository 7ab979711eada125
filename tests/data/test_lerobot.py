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

from compass.data import lerobot
from compass.data.demos import load_demos
from compass.data.episodes import DatasetError
from compass.data.lerobot import ExportError, export_lerobot, task_string
from compass.sim.bodies import physical_features
from compass.sim.embodiments import get_embodiment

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


def test_lerobot_reader_loads_the_export(exported: Path, tiny_demos: Path, tmp_path: Path) -> None:
    arrays, attrs = load_demos(tiny_demos)
    frames = len(arrays["episode"])
    starts = np.flatnonzero(np.r_[True, np.diff(arrays["episode"]) != 0])
    picks = [0, int(starts[-1]), int(starts[-1]) + 7, frames - 1]
    env = {
        **os.environ,
        "HF_HUB_OFFLINE": "1",
        "HF_DATASETS_OFFLINE": "1",
        "HF_HOME": str(tmp_path / "hf"),
        "PYTHONPATH": str(READER_DIR / "standin"),
    }
    run = subprocess.run(
        [str(_reader_python()), str(READER_DIR / "read_dataset.py"), str(exported), *map(str, picks)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    seen = json.loads(run.stdout.strip().splitlines()[-1])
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
    doctor = Path(sys.executable).parent / "lerobot-doctor"
    run = subprocess.run([str(doctor), "check", str(exported), "--ci"], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout[-3000:]
    report = json.loads(run.stdout[: run.stdout.rindex("}") + 1])
    assert report["codebase_version"] == "v3.0" and report["summary"]["FAIL"] == 0
    names = {c["name"]: c["severity"] for c in report["checks"]}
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


def test_export_refuses_existing_out_and_specialist_data(
    exported: Path, tiny_demos: Path, tmp_path: Path
) -> None:
    with pytest.raises(ExportError, match="exists; use another --out or --force"):
        export_lerobot(tiny_demos, exported)
    specialist = tmp_path / "specialist.h5"
    with h5py.File(specialist, "w") as f:
        f.create_dataset("p_hat", data=np.zeros((4, 34), np.float32))
    with pytest.raises(ExportError, match="specialist rollout holds the base's latent"):
        export_lerobot(specialist, tmp_path / "out")
    with pytest.raises(DatasetError, match="file not found"):
        export_lerobot(tmp_path / "none.h5", tmp_path / "out")
    assert not (tmp_path / "out").exists()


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

"""Smoke tests of the ``compass`` command line: each command runs, or refuses in one line."""

from __future__ import annotations

import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from compass import __version__
from compass.cli import main

SMALL = ["--height", "32", "--width", "48"]


def _only_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("compass: error: ")
    return lines[0]


def test_view_writes_png(tmp_path: Path) -> None:
    out = tmp_path / "deep" / "folder" / "view.png"
    assert main(["sim", "view", "--scene", "office", "--embodiment", "h1", "--out", str(out), *SMALL]) == 0
    image = iio.imread(out)
    assert image.ndim == 3 and image.shape[2] in (3, 4)
    assert image.shape[0] > 300 and image.shape[1] > 500
    assert image.dtype == np.uint8 and image.std() > 10
    assert sorted(p.name for p in out.parent.iterdir()) == ["view.png"]


def test_video_writes_gif_with_one_frame_per_step(tmp_path: Path) -> None:
    out = tmp_path / "run.gif"
    argv = ["sim", "video", "--scene", "office", "--embodiment", "carter", "--steps", "8"]
    assert main([*argv, "--out", str(out), *SMALL]) == 0
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 8
    assert frames.shape[1:3] == (320, 640)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.gif"]


def test_video_random_policy_mp4(tmp_path: Path) -> None:
    out = tmp_path / "run.mp4"
    argv = ["sim", "video", "--scene", "lab", "--embodiment", "spot", "--policy", "random"]
    assert main([*argv, "--steps", "5", "--out", str(out), *SMALL]) == 0
    assert out.stat().st_size > 1000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mp4"]


@pytest.mark.parametrize(("flag", "value"), [("--embodiment", "wall-e"), ("--scene", "moonbase")])
def test_unknown_name_is_one_error_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str, value: str
) -> None:
    out = tmp_path / "sub" / "view.png"
    assert main(["sim", "view", flag, value, "--out", str(out), *SMALL]) == 2
    line = _only_error_line(capsys)
    assert f"'{value}'" in line
    assert not out.exists()
    assert not any(tmp_path.rglob("*.png"))


@pytest.mark.parametrize(
    ("command", "name"), [("view", "view.jpg"), ("video", "run.avi"), ("video", "run.png")]
)
def test_bad_suffix_is_one_error_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str, name: str
) -> None:
    out = tmp_path / name
    assert main(["sim", command, "--out", str(out), *SMALL]) == 2
    assert name in _only_error_line(capsys)
    assert list(tmp_path.iterdir()) == []


def test_bad_camera_size_is_one_error_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "view.png"
    assert main(["sim", "view", "--height", "2", "--out", str(out)]) == 2
    assert "--height" in _only_error_line(capsys)  # names the flag typed
    assert not out.exists()


def test_usage_errors_return_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "view"]) == 2
    assert "--out" in _only_error_line(capsys)
    assert main(["sim", "video", "--policy", "clever", "--out", "x.gif"]) == 2
    assert "clever" in _only_error_line(capsys)


def test_pipeline_rejects_unknown_stage(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["pipeline", "--preset", "quick", "--root", str(tmp_path), "--force", "nope"]) == 2
    assert "unknown stage 'nope'" in _only_error_line(capsys)


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--version"]) == 0
    assert __version__ in capsys.readouterr().out


def test_module_entry_point_and_a_light_parser() -> None:
    """``python -m compass.cli`` (torchrun's way in) runs the command; ``--help`` loads no torch."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from compass.cli import build_parser\n"
        "build_parser()\n"
        "heavy = {'torch', 'numba', 'matplotlib', 'rsl_rl', 'tensorboard', 'scipy'}\n"
        "print(sorted(heavy & set(sys.modules)))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"
    done = subprocess.run([sys.executable, "-m", "compass.cli", "--version"], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == f"compass {__version__}"


def test_export_and_play_cli(tiny_runs, tmp_path, capsys):
    out = tmp_path / "g.onnx"
    assert (
        main(["export", "--policy", str(tiny_runs["generalist"]), "--embodiment", "h1", "--out", str(out)])
        == 0
    )
    assert "generalist-physical for h1" in capsys.readouterr().out
    video = tmp_path / "play.gif"
    args = ["play", "--model", str(out), "--embodiment", "h1", "--scene", "office", "--out", str(video)]
    assert main([*args, "--trials", "2", "--num-envs", "2", "--steps", "4"]) == 0
    assert video.stat().st_size > 0 and "office" in capsys.readouterr().out
    assert main(["export", "--policy", str(tiny_runs["generalist"]), "--out", str(tmp_path / "x.onnx")]) == 2
    assert "needs --embodiment" in capsys.readouterr().err
    assert main(["export", "--policy", str(tiny_runs["base"]), "--out", str(tmp_path / "x.pt")]) == 2
    assert main(["play", "--model", str(tmp_path / "missing.onnx")]) == 2
    assert not (tmp_path / "x.onnx").exists()


def test_cli_refuses_bad_worker_flags() -> None:
    assert main(["pipeline", "--workers", "0"]) == 2
    assert main(["pipeline", "--workers", "many"]) == 2
    assert main(["benchmark", "--job-threads", "0"]) == 2


def test_train_rl_on_a_comma_list_trains_one_policy_shared_by_those_robots(tiny_base_run, tmp_path, capsys):
    """``--embodiment h1,spot,carter``: one shared residual policy (its batch cut to 3 x 2 envs);
    ``compass record`` then needs the robot to record, and ``compass eval`` runs it on a robot it never saw."""
    from compass.policies.loading import load_specialist

    out = tmp_path / "rl"
    args = ["train", "rl", "--embodiment", "h1,spot,carter", "--base", str(tiny_base_run), "--out", str(out)]
    assert main([*args, "--preset", "quick", "--iterations", "1", "--set", "steps_per_env=2"]) == 0
    spec = load_specialist(out)
    assert spec.cfg.bodies == ("h1", "spot", "carter")
    capsys.readouterr()  # the training's progress bar
    record = [
        "record",
        "--policy",
        str(out),
        "--out",
        str(tmp_path / "d.h5"),
        "--episodes",
        "1",
        "--num-envs",
        "1",
    ]
    assert main(record) == 2 and "name the one to record" in _only_error_line(capsys)
    assert main([*record, "--embodiment", "g1", "--scene", "office"]) == 0
    evaluate = ["eval", "--policy", str(out), "--embodiment", "digit", "--scenes", "office", "--trials", "1"]
    assert main([*evaluate, "--num-envs", "1", "--out", str(tmp_path / "e.json")]) == 0
    assert (tmp_path / "e.json").is_file()


def test_eval_with_a_body_estimator_fills_in_what_the_robot_file_leaves_out(
    tmp_path: Path, tiny_generalist_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    est = tmp_path / "est"
    sets = ["--set", "bodies=6", "--set", "drives=4", "--set", "steps=20", "--set", "hidden=[32]"]
    assert main(["train", "estimator", "--out", str(est), *sets]) == 0
    assert {p.name for p in est.iterdir()} == {"estimator.pt", "estimator.onnx"}
    robot = tmp_path / "walker.yaml"
    robot.write_text(
        "name: walker\nkind: humanoid\nheight: 1.5\nfootprint: {shape: circle, radius: 0.25}\n"
        "camera: {height: 1.3, forward: 0.1, pitch_deg: 10}\nlimits: {vx_max: 0.8, vy_max: 0.3, wz_max: 1.0}\n"
    )
    capsys.readouterr()
    out = tmp_path / "e.json"
    evaluate = [
        "eval",
        "--policy",
        str(tiny_generalist_run),
        "--scenes",
        "warehouse_single_rack",
        "--trials",
        "2",
    ]
    argv = [
        *evaluate,
        "--num-envs",
        "2",
        "--embodiment",
        str(robot),
        "--estimator",
        str(est),
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "estimated" in printed
    result = json.loads(out.read_text())
    if "estimated" in result:  # an env drove the 3 s a reading needs
        assert set(result["estimated"]) == {"lag_tau", "accel_limit", "command_delay_steps", "tracking_noise"}
    builtin = [*evaluate, "--num-envs", "1", "--embodiment", "h1", "--estimator", str(est)]
    assert main(builtin) == 2 and "states every field" in _only_error_line(capsys)
    assert main(
        [*builtin, "--estimate", "lag_tau,height"]
    ) == 2 and "cannot estimate height" in _only_error_line(capsys)
    assert main([*evaluate, "--estimate", "all"]) == 2 and "needs --estimator" in _only_error_line(capsys)
    teacher = ["eval", "--policy", "teacher", "--scenes", "office", "--trials", "1", "--estimator", str(est)]
    assert main([*teacher, "--estimate", "all"]) == 2 and "no embedding" in _only_error_line(capsys)


def test_eval_drives_behind_the_collision_check_unless_told_off(tmp_path, capsys):
    results = {}
    for check in ("on", "off"):
        out = tmp_path / f"{check}.json"
        argv = ["eval", "--policy", "follower", "--embodiment", "h1", "--scenes", "office", "--trials", "2",
                "--num-envs", "2", "--collision-check", check, "--out", str(out)]  # fmt: skip
        assert main(argv) == 0
        results[check] = json.loads(out.read_text())["results"][0]
    capsys.readouterr()
    assert results["on"]["collision_check"] and results["on"]["checks_replaced"] is not None
    assert not results["off"]["collision_check"] and results["off"]["checks_replaced"] is None
    assert main(["eval", "--policy", "follower", "--collision-check", "maybe"]) == 2

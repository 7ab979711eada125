import pytest

from compass.files import atomic_output


@pytest.mark.parametrize("folder", [False, True])
def test_a_failed_write_leaves_nothing_behind(tmp_path, folder):
    target = tmp_path / "out" / "frame.png"
    with pytest.raises(RuntimeError), atomic_output(target) as tmp:
        if folder:
            tmp.mkdir()
            tmp = tmp / "part"
        tmp.write_bytes(b"half a frame")
        raise RuntimeError("encoder died")
    assert list(tmp_path.rglob("*")) == [tmp_path / "out"]


def test_a_finished_write_replaces_the_target(tmp_path):
    target = tmp_path / "config.yaml"
    target.write_text("old: 1\n")
    with atomic_output(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".yaml"
        tmp.write_text("new: 2\n")
        assert target.read_text() == "old: 1\n"
    assert target.read_text() == "new: 2\n"
    assert list(tmp_path.iterdir()) == [target]


def test_a_folder_replaces_an_existing_folder(tmp_path):
    target = tmp_path / "step_0000500"
    target.mkdir()
    (target / "stale.json").write_text("{}")
    with atomic_output(target) as tmp:
        tmp.mkdir()
        (tmp / "meta.json").write_text('{"step": 500}')
    assert [p.name for p in target.iterdir()] == ["meta.json"]
    assert list(tmp_path.iterdir()) == [target]

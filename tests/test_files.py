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


def test_a_figure_is_saved_complete_in_the_format_of_its_suffix_or_not_at_all(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from compass.files import save_figure

    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    png = save_figure(fig, tmp_path / "sr.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert save_figure(fig, tmp_path / "sr.pdf").read_bytes()[:5] == b"%PDF-"

    class Broken:
        def savefig(self, path, dpi):
            path.write_bytes(b"half a png")
            raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        save_figure(Broken(), tmp_path / "wtt.png")
    plt.close(fig)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sr.pdf", "sr.png"]


def test_a_report_killed_while_written_is_absent_not_half_there(tmp_path, monkeypatch):
    """A stage's done-check trusts ``table.md``: a kill while writing it must not leave one."""
    from compass.eval.zero_shot import write_zero_shot_report

    def killed(fig, path, dpi=110):
        raise KeyboardInterrupt

    monkeypatch.setattr("compass.eval.zero_shot.save_figure", killed)
    with pytest.raises(KeyboardInterrupt):
        write_zero_shot_report(tmp_path, ["office"], 2, [0, 1], [])
    assert not (tmp_path / "table.md").exists()  # written last, after the curve

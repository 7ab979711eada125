from __future__ import annotations

import time

from tqdm import tqdm

from compass.progress import progress_bar


def _updates(err: str) -> list[str]:
    return [u for u in err.replace("\n", "\r").split("\r") if u.strip()]


def test_progress_in_a_log_file_prints_start_and_end_not_every_step(capsys):
    for _ in tqdm(range(40), desc="plain"):  # what tqdm alone writes to a log file
        time.sleep(0.01)
    assert len(_updates(capsys.readouterr().err)) > 2
    for _ in progress_bar(range(40), desc="work"):
        time.sleep(0.01)
    updates = _updates(capsys.readouterr().err)
    assert len(updates) == 2, updates  # 0/40 and 40/40: a line per 30 s at most
    assert "work" in updates[-1] and "40/40" in updates[-1]
    for _ in progress_bar(range(10), show=False):
        pass
    assert capsys.readouterr().err == ""

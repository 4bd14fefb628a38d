"""The run's progress bar and final line cover both phases (GAN, then encoder), with an ETA."""

from __future__ import annotations

import json

import pytest

from rank3dgan.training.monitor import RunLog, _duration

pytest.importorskip("tqdm")


def test_one_bar_counts_gan_and_encoder_steps(tmp_path):
    log = RunLog(tmp_path, {"GAN": 3, "encoder": 2}, progress=True)
    log.begin("GAN")
    assert log.bar.total == 5 and log.bar.desc.startswith("GAN (then 2 encoder)")
    for _ in range(3):
        log.advance({"critic": 0.5})
    meter = str(log.bar)
    assert "3/5" in meter and "<" in meter  # elapsed<remaining: the ETA of both phases
    log.begin("encoder")
    assert log.bar.desc.startswith("encoder") and "critic" not in str(log.bar)
    for _ in range(2):
        log.advance()
    log.record(5, {"encoder/loss": 1.0})
    assert log.bar.n == 5
    assert log.summary().startswith("3 GAN + 2 encoder steps in ")
    log.close()
    assert json.loads((tmp_path / "log.jsonl").read_text())["step"] == 5


def test_a_resumed_run_starts_the_bar_where_it_was(tmp_path):
    log = RunLog(tmp_path, {"GAN": 4, "encoder": 3}, {"GAN": 4, "encoder": 1}, progress=True)
    log.begin("GAN")
    assert log.bar.n == 5 and log.bar.total == 7
    log.begin("encoder")
    log.advance()
    assert log.summary().startswith("4 GAN + 2 encoder steps")
    log.close()


def test_other_ranks_show_and_write_nothing(tmp_path):
    log = RunLog(tmp_path, {"GAN": 2, "encoder": 0}, enabled=False, progress=True)
    log.begin("GAN")
    log.advance()
    log.record(1, {"x": 1.0})
    assert log.bar is None and not (tmp_path / "log.jsonl").exists()


@pytest.mark.parametrize("seconds, text", [(4.6, "5s"), (547, "9m07s"), (3720, "1h02m")])
def test_durations_read_like_a_clock(seconds, text):
    assert _duration(seconds) == text

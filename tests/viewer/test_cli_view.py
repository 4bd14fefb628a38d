"""``rank3dgan view``: refuses a bad checkpoint before listening, binds 127.0.0.1 by default."""

from __future__ import annotations

import subprocess
import sys
import urllib.request

import pytest
import torch

from rank3dgan.cli import build_parser, main


@pytest.fixture
def no_server(monkeypatch):
    """Fail the test if a viser server is started."""
    import viser

    def refuse(*args, **kwargs):
        raise AssertionError("a server was started for a bad request")

    monkeypatch.setattr(viser, "ViserServer", refuse)


def test_defaults_bind_this_machine_only():
    args = build_parser().parse_args(["view", "--checkpoint", "c.pt"])
    assert (args.host, args.port, args.device) == ("127.0.0.1", 8080, "cpu")


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--checkpoint", "missing.pt"], "missing.pt: no checkpoint there"),
        (["--checkpoint", "{ckpt}", "--port", "70000"], "--port 70000 is not a TCP port"),
    ],
)
def test_bad_requests_exit_2_before_serving(argv, match, viewer_checkpoint, capsys, no_server):
    argv = [a.replace("{ckpt}", str(viewer_checkpoint)) for a in argv]
    assert main(["view", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rank3dgan: error: ") and match in err


def test_broken_checkpoint_one_error_line_no_traceback(viewer_checkpoint, tmp_path):
    state = torch.load(viewer_checkpoint, weights_only=True)
    del state["generator_ema"]
    broken = tmp_path / "broken.pt"
    torch.save(state, broken)
    run = subprocess.run(
        [sys.executable, "-m", "rank3dgan", "view", "--checkpoint", str(broken), "--port", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2, run.stderr
    assert run.stderr.startswith("rank3dgan: error: ") and run.stderr.count("\n") == 1
    assert "Traceback" not in run.stderr and str(broken) in run.stderr


def test_server_listens_on_loopback_and_serves_the_client(viewer_checkpoint):
    from rank3dgan.viewer import start_viewer

    app = start_viewer(viewer_checkpoint, port=0)
    try:
        assert app.server.get_host() == "127.0.0.1" and app.url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(app.url, timeout=10) as response:
            assert response.status == 200 and b"<html" in response.read().lower()
    finally:
        app.stop()

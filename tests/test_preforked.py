"""Stage commands forked from a server that imported them once (:mod:`pipeline.preforked`):
the exit code, output and environment of ``python -m pipeline``, and no child outliving the
server however it ends."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import httpx

from pipeline.preforked import Preforked
from tests.conftest import REPO, free_port


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return not Path(f"/proc/{pid}/stat").read_text().split(") ")[1].startswith("Z")


def test_a_child_runs_the_command_as_python_m_pipeline_would(tmp_path):
    env = {**os.environ, "PIPELINE_JOBS": "1", "MARK": "this stage"}
    with Preforked(["pipeline.code_command"], REPO) as server:
        ok = server.launch(["code", "--out", "recorded", "decode"], env, tmp_path, tmp_path / "ok")
        usage = server.launch(["code"], env, tmp_path, tmp_path / "usage")
        refused = server.launch(["code", "--out", "x", "nosuch"], env, tmp_path, tmp_path / "no")
        codes = [c.wait(60) for c in (ok, usage, refused)]
    assert codes == [0, 2, 2]
    record = json.loads((tmp_path / "recorded" / "decode.json").read_text())
    assert record["command"] == "decode" and "pipeline/decode/stage.py" in record["files"]
    assert "code of 1 commands recorded in recorded" in (tmp_path / "ok").read_text()
    assert "the following arguments are required" in (tmp_path / "usage").read_text()
    assert (tmp_path / "no").read_text() == (
        "error: dvc.yaml: no command nosuch; choose among " + ", ".join(_commands()) + "\n"
    )


def test_a_child_can_keep_its_stderr_apart(tmp_path):
    """With ``errors``, what the command prints goes to ``log`` and its error lines to
    ``errors`` (how the suite's ``run_pipeline`` tells them apart)."""
    env = {**os.environ, "PIPELINE_JOBS": "1"}
    out, err = tmp_path / "out", tmp_path / "err"
    with Preforked(["pipeline.code_command"], REPO) as server:
        ok = server.launch(["code", "--out", "recorded", "mask"], env, tmp_path, out, err)
        assert ok.wait(60) == 0
        assert "code of 1 commands recorded" in out.read_text() and err.read_text() == ""
        refused = server.launch(["code", "--out", "x", "nosuch"], env, tmp_path, out, err)
        assert refused.wait(60) == 2
    assert out.read_text() == "" and err.read_text().startswith("error: dvc.yaml: no command")


def test_children_ending_together_are_each_reported(tmp_path):
    """Eight commands started at once end at nearly the same moment: every end is seen
    (answers that arrive together in the pipe are all read)."""
    with Preforked(["pipeline.code_command"], REPO) as server:
        children = [
            server.launch(
                ["code", "--out", f"out{k}", "mask"],
                dict(os.environ),
                tmp_path,
                tmp_path / f"{k}.log",
            )
            for k in range(8)
        ]
        assert [c.wait(30) for c in children] == [0] * 8
    assert len(list(tmp_path.glob("out*/mask.json"))) == 8


def _commands() -> list[str]:
    from pipeline.cli import COMMANDS

    return list(COMMANDS)


def test_no_child_outlives_the_server(tmp_path):
    """A child still running when the server is closed is ended; when the server is
    killed outright, the kernel ends its children (PR_SET_PDEATHSIG)."""
    for ending in ("closed", "killed"):
        port = free_port()
        server = Preforked(["pipeline.annotation.command"], REPO)
        argv = ["serve", "--masks", str(tmp_path), "--annotations", str(tmp_path / "notes")]
        child = server.launch(
            [*argv, "--port", str(port)], dict(os.environ), tmp_path, tmp_path / f"{ending}.log"
        )
        deadline = time.monotonic() + 60
        while True:
            try:
                httpx.get(f"http://127.0.0.1:{port}/api/libraries", timeout=1)
                break
            except httpx.HTTPError:
                assert time.monotonic() < deadline, (tmp_path / f"{ending}.log").read_text()
                time.sleep(0.1)
        assert _alive(child.pid) and child.poll() is None
        if ending == "closed":
            server.close()
        else:
            os.kill(server.process.pid, signal.SIGKILL)
            server.process.wait()
            assert child.poll() == -signal.SIGKILL  # reported as ended with the server
        deadline = time.monotonic() + 10
        while _alive(child.pid):
            assert time.monotonic() < deadline, f"the child outlived the {ending} server"
            time.sleep(0.05)

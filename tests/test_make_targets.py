"""``make view`` with its port taken, and the shape of ``make test``'s output (one summary line per suite)."""

from __future__ import annotations

import re
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT

LEAFCUBE = Path(sys.executable).with_name("leafcube")
STAMPS = ["-o", ".venv/.installed", "-o", "client/node_modules/.package-lock.json"]

pytestmark = pytest.mark.skipif(
    shutil.which("make") is None or shutil.which("node") is None, reason="make and node are needed"
)


def _make(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["make", "--no-print-directory", "-C", str(ROOT), *STAMPS, f"LEAFCUBE={LEAFCUBE}", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_make_view_with_its_port_taken_says_so_in_one_line(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = _make("view", f"BUILD={tmp_path}", f"PORT={port}")
        again = _make("view", f"BUILD={tmp_path}", f"PORT={port}", f"MAP={tmp_path}/sample/leafcube_sample.bsp")
    assert done.returncode != 0
    said = [line for line in done.stderr.splitlines() if line.startswith("leafcube server: ")]
    assert len(said) == 1, done.stderr
    m = re.fullmatch(rf"leafcube server: port {port} on 127\.0\.0\.1 is already in use: pick another, "
                     r"e\.g\. make view PORT=(\d+)", said[0])  # fmt: skip
    assert m and int(m[1]) != port, said[0]
    assert "Error" not in said[0] and "    at " not in done.stderr and "node:" not in done.stderr, done.stderr
    # The suggestion keeps the MAP the command was given.
    assert again.returncode != 0
    assert f"e.g. make view MAP={tmp_path}/sample/leafcube_sample.bsp PORT=" in again.stderr, again.stderr


def test_make_view_refuses_a_port_that_is_not_a_number(tmp_path: Path) -> None:
    done = _make("view", f"BUILD={tmp_path}", "PORT=80x")
    assert done.returncode != 0
    said = [line for line in done.stderr.splitlines() if line.startswith("leafcube server: ")]
    assert said == ["leafcube server: port 80x is not a port number (0 to 65535; 0 picks a free one)"], done.stderr


def test_make_test_sends_the_node_tap_to_files_and_summarises_each_suite() -> None:
    """`make -n test` (the $(MAKE) line runs, as make runs recursive lines under -n): the client and browser
    runs go through client/test/summarize.mjs, which keeps their TAP in build/ and prints one summary line."""
    done = _make("-n", "test")
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert "node client/test/summarize.mjs --name client --log build/test-client.tap -- npm --prefix client test" in out
    assert "node client/test/summarize.mjs --name browser --log build/test-browser.tap -- make" in out
    browser_run = "node --test --test-concurrency=1 test/browser/*.test.mjs"
    assert browser_run in out, "the browser run, as the sub-make would run it"
    assert out.index("pytest -q") < out.index("--name client") < out.index("--name browser")

"""Ctrl-C (SIGINT) stops a run within a fraction of a second in both backends, keeps the
rows computed so far and says so; the progress bar stays off when standard error is not a
terminal."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

import ptmc
from ptmc.runtime.monitor import Monitor, sigint_stops, stop_all
from ptmc.runtime.results import read_csv

LONG = 1e5  # s of modelica_first: minutes of integration in either backend


@pytest.fixture(scope="module")
def first():
    model = ptmc.load("stdlib:modelica_first")
    assert model.compiled.c_library is not None  # built (and cached) before any timing
    return model


@pytest.mark.parametrize("backend", ["c", "python"])
def test_sigint_stops_the_api_run(first, backend):
    sent = {}

    def interrupt():
        sent["at"] = time.perf_counter()
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Timer(1.0, interrupt)
    timer.start()
    with pytest.raises(ptmc.Interrupted, match="interrupted at t = ") as info:
        first.simulate(LONG, dt_out=10, backend=backend)
    latency = time.perf_counter() - sent["at"]
    assert latency < 0.5, latency
    results = info.value.results
    assert results is not None and 0 < len(results.time)
    assert results.time[-1] < LONG and results.time[-1] <= info.value.time + 10


@pytest.mark.parametrize("backend", ["c", "python"])
def test_sigint_stops_the_cli_and_writes_the_rows(first, backend, tmp_path):
    out = tmp_path / "out.csv"
    # PTMC_PROGRESS=always: the bar on a pipe, so that its first line says the run is on
    proc = subprocess.Popen(
        [sys.executable, "-m", "ptmc.cli", "simulate", "stdlib:modelica_first", "--t-end",
         str(LONG), "--dt-out", "10", "--backend", backend, "-o", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        env={**os.environ, "PTMC_PROGRESS": "always"})
    seen = b""
    while b"simulate:" not in seen:  # integrating (the bar appears after 1 s of it)
        byte = proc.stderr.read(1)
        assert byte, "the run ended before it was interrupted"
        seen += byte
    sent = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    err = (seen + proc.stderr.read()).decode()
    proc.wait(30)
    elapsed = time.perf_counter() - sent
    assert proc.returncode == 130, err
    assert "ptmc: interrupted: interrupted at t = " in err
    assert " written to " in err and "Traceback" not in err
    assert elapsed < 3.0, elapsed  # stop, write the CSV, exit
    rows = read_csv(out)
    assert 1 <= len(rows["time"]) and rows["time"][-1] < LONG


def test_a_sigint_during_a_finaliser_still_stops_a_python_run():
    """A KeyboardInterrupt raised inside a finaliser (a C result freed while the Python
    loop runs) is only printed, so a run that relied on it went on for ever (seen as a
    full-suite hang of the test above); during a Python run SIGINT sets the stop flag,
    which the loop polls, and a stop the loop did not take is a KeyboardInterrupt after."""
    class Finaliser:
        def __del__(self):
            signal.raise_signal(signal.SIGINT)

    monitor = Monitor(1.0)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            with sigint_stops(monitor):
                Finaliser()  # (freed at once: SIGINT inside its __del__)
                for _ in range(1000):  # (the handler runs between bytecodes)
                    if monitor.stopping:
                        break
                assert monitor.stopping
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_stop_request_from_another_thread_ends_the_run(first):
    """A stop asked for from another thread (an API user's cancel button): stop_all()."""
    for backend in ("c", "python"):
        box = {}

        def run(backend=backend, box=box):
            try:
                first.simulate(LONG, dt_out=0.5, backend=backend)
            except ptmc.Interrupted as err:
                box["err"] = err

        thread = threading.Thread(target=run)
        thread.start()
        time.sleep(1.0)
        assert thread.is_alive()
        stop_all()
        thread.join(2.0)
        assert not thread.is_alive() and "err" in box, backend
        assert len(box["err"].results.time) > 1


def test_no_progress_bar_without_a_terminal(first, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "ptmc.cli", "simulate", "stdlib:modelica_first", "--t-end",
         "3000", "--dt-out", "10", "-o", str(tmp_path / "out.csv")], capture_output=True,
        text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "%|" not in proc.stderr and "\r" not in proc.stderr


def test_progress_bar_on_a_terminal(first, tmp_path):
    """On a terminal a run longer than a second draws a tqdm bar; --quiet turns it off."""
    pty = pytest.importorskip("pty")
    shown = []
    for quiet in (False, True):
        master, slave = pty.openpty()
        # long enough (about 3 s in C here) to pass the bar's one-second delay
        argv = [sys.executable, "-m", "ptmc.cli", "simulate", "stdlib:modelica_first",
                "--t-end", "25000", "--dt-out", "50", "-o", str(tmp_path / "out.csv")]
        proc = subprocess.Popen(argv + (["--quiet"] if quiet else []), stdout=subprocess.PIPE,
                                stderr=slave)
        os.close(slave)
        text = b""
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # the terminal closed: the process is done
                break
            if not chunk:
                break
            text += chunk
        proc.wait(120)
        os.close(master)
        assert proc.returncode == 0
        shown.append(b"%|" in text and b"simulate" in text)
    assert shown == [True, False]

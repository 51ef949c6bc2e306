"""Progress and interruption of a run, for both backends.

A :class:`Monitor` is the link between one simulation and its caller: the integrator
writes the time it has reached into it once per step (the Python loop directly, the C
engine through its ``ptmc_monitor`` struct, ``runtime/c/ptmc_engine.h``), and the caller
may ask it to stop. :func:`monitoring` makes a monitor the current one for the code inside
(a context variable, so concurrent runs in other threads or tasks keep their own) and
optionally shows a tqdm progress bar on standard error that appears only when the run
lasts longer than :data:`PROGRESS_DELAY` seconds and only on a terminal (or everywhere
with ``PTMC_PROGRESS=always`` in the environment).

Ctrl-C (SIGINT): during a Python backend run (:func:`sigint_stops`) a SIGINT handler sets
the monitor's stop flag, which the loop sees at its next step and turns into
:class:`~ptmc.core.errors.Interrupted` carrying the rows computed so far (a
KeyboardInterrupt itself could be lost: one raised inside a finaliser, such as a C
result's being freed, is only printed, and the run would go on); the C backend runs
the engine in the main thread with a SIGINT handler that sets the monitor's stop flag (the
engine calls back into Python every few hundredths of a second, where the handler runs),
the engine sees the flag at its next step and the same error carries its partial rows.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import contextvars
import ctypes
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

PROGRESS_DELAY = 1.0     # s: runs shorter than this show no bar
PROGRESS_INTERVAL = 0.1  # s: how often the bar is refreshed


POLL = ctypes.CFUNCTYPE(None)


class CMonitor(ctypes.Structure):
    """``ptmc_monitor`` of ptmc_engine.h: ``stop`` (set to end the run), ``time`` [s],
    ``poll`` (called by the engine from the running thread now and then; NULL: never)."""

    _fields_ = [("stop", ctypes.c_int), ("time", ctypes.c_double), ("poll", POLL)]


# The engine's poll: entering Python code lets the interpreter run the signal handlers
# that are pending in the main thread (a Ctrl-C during a C call made there).
_RUN_PENDING_HANDLERS = POLL(lambda: None)


class Monitor:
    """One run's progress: ``time`` reached [s] of ``t_end``, over ``members`` parameter
    sets run one after the other (``member``: the one running); ``stop`` requested."""

    def __init__(self, t_end: float = 1.0, members: int = 1):
        self.t_end = float(t_end)
        self.members = max(int(members), 1)
        self.member = 0
        self.c = CMonitor(0, 0.0)
        self._time = 0.0

    @property
    def time(self) -> float:
        """The time reached by the running member [s] (the C engine's, while it runs)."""
        return max(self._time, self.c.time)

    @time.setter
    def time(self, value: float) -> None:
        self._time = float(value)

    def start_member(self, member: int) -> None:
        self.member = member
        self._time = 0.0
        self.c.time = 0.0

    @property
    def fraction(self) -> float:
        """How much of the whole run (all members) is done, 0 … 1."""
        done = (self.member + min(self.time / self.t_end, 1.0)) / self.members
        return min(max(done, 0.0), 1.0)

    def request_stop(self) -> None:
        self.c.stop = 1

    @property
    def stopping(self) -> bool:
        return bool(self.c.stop)


ACTIVE: set[Monitor] = set()  # the monitors of the runs in progress (all threads)


def stop_all() -> None:
    """Ask every run in progress, in any thread, to stop (each raises Interrupted)."""
    for monitor in list(ACTIVE):
        monitor.request_stop()


_CURRENT: contextvars.ContextVar[Monitor | None] = contextvars.ContextVar("ptmc_monitor",
                                                                        default=None)


def current() -> Monitor | None:
    """The monitor of the run in progress in this context (None: nobody watches)."""
    return _CURRENT.get()


@contextlib.contextmanager
def monitoring(t_end: float, members: int = 1, progress: bool = False,
               label: str = "simulate") -> Iterator[Monitor]:
    """Make a new monitor current for the block; with ``progress`` and a terminal on
    standard error, show a tqdm bar (simulated seconds) once the run passes
    :data:`PROGRESS_DELAY`."""
    monitor = Monitor(t_end, members)
    token = _CURRENT.set(monitor)
    ACTIVE.add(monitor)
    bar = _start_bar(monitor, label) if progress and _is_terminal() else None
    try:
        yield monitor
    finally:
        ACTIVE.discard(monitor)
        _CURRENT.reset(token)
        if bar is not None:
            bar()


def _is_terminal() -> bool:
    """Standard error is a terminal (or ``$PTMC_PROGRESS`` is ``always``: logs, tests)."""
    if os.environ.get("PTMC_PROGRESS", "") == "always":
        return True
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _start_bar(monitor: Monitor, label: str) -> Callable[[], None] | None:
    """A thread that draws the bar; returns the function that stops and clears it."""
    try:
        from tqdm import tqdm
    except ImportError:  # no bar without tqdm (pip install 'ptmc[progress]')
        return None
    done = threading.Event()
    total = monitor.t_end * monitor.members
    try:  # a terminal that reports no size (0 x 0) gets 80 x 24 (tqdm draws nothing at 0)
        size = os.get_terminal_size(sys.stderr.fileno())
        width, height = size.columns or 80, size.lines or 24
    except (OSError, ValueError, AttributeError):
        width, height = 80, 24

    def draw() -> None:
        if done.wait(PROGRESS_DELAY):
            return
        with tqdm(total=total, unit="s", unit_scale=True, desc=label, leave=False,
                  file=sys.stderr, ncols=min(width, 100), nrows=height,
                  bar_format="{desc}: {percentage:3.0f}%|{bar}| t = {n:.4g} of {total:.4g} s "
                  "[{elapsed}<{remaining}]") as bar:
            while not done.wait(PROGRESS_INTERVAL):
                bar.n = monitor.fraction * total
                bar.refresh()

    thread = threading.Thread(target=draw, name="ptmc-progress", daemon=True)
    thread.start()

    def stop() -> None:
        done.set()
        thread.join(1.0)

    return stop


_worker: concurrent.futures.ThreadPoolExecutor | None = None


def _executor() -> concurrent.futures.ThreadPoolExecutor:
    """The one worker thread that runs C calls for the main thread, started once: a thread
    per call cost more than a short run (tens of microseconds, more on a loaded machine)."""
    global _worker
    if _worker is None:
        _worker = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="ptmc-c-run")
    return _worker


def _forget_worker() -> None:
    global _worker
    _worker = None  # a forked child has no copy of the thread: it starts its own


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_worker)


@contextlib.contextmanager
def sigint_stops(monitor: Monitor) -> Iterator[None]:
    """Within the block (a Python backend run in the main thread), SIGINT sets the
    monitor's stop flag instead of raising KeyboardInterrupt wherever the interpreter
    happens to be; a stop asked for that the run did not turn into Interrupted (it came
    after the loop) is a KeyboardInterrupt when the block ends, so no Ctrl-C is lost. A
    handler installed outside Python, or another thread, is left as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)
    if previous is None:
        yield
        return
    pressed = []

    def handler(signum, frame) -> None:
        pressed.append(signum)
        monitor.request_stop()

    signal.signal(signal.SIGINT, handler)
    finished = False
    try:
        yield
        finished = True
    finally:
        signal.signal(signal.SIGINT, previous)
    if finished and pressed and previous is signal.default_int_handler:
        raise KeyboardInterrupt


def call_interruptible(function: Callable[[], Any], monitor: Monitor | None) -> Any:
    """``function()`` (a C call that polls ``monitor``) such that Ctrl-C asks it to stop.

    In the main thread the call runs right there, with a SIGINT handler that sets the
    monitor's stop flag; the engine calls the monitor's poll every few hundredths of a
    second of CPU time, which lets Python run that handler (a worker thread, as before,
    cost ~60 µs of hand-over a call: a quarter of a short run). Where the handler cannot be
    replaced (one installed outside Python), the call goes to the worker thread and the main
    thread turns its KeyboardInterrupt into the stop flag. Without a monitor, or outside the
    main thread, a plain call."""
    if monitor is None or threading.current_thread() is not threading.main_thread():
        return function()
    previous = signal.getsignal(signal.SIGINT)
    if previous is None:
        return _in_worker(function, monitor)
    signal.signal(signal.SIGINT, lambda signum, frame: monitor.request_stop())
    monitor.c.poll = _RUN_PENDING_HANDLERS
    try:
        return function()  # (a Ctrl-C after its last poll is lost, as with the worker)
    finally:
        monitor.c.poll = POLL()
        signal.signal(signal.SIGINT, previous)


def _in_worker(function: Callable[[], Any], monitor: Monitor) -> Any:
    future = _executor().submit(function)
    while not future.done():
        try:
            concurrent.futures.wait((future,), timeout=0.05)
        except KeyboardInterrupt:  # the engine stops at its next step
            monitor.request_stop()
    return future.result()

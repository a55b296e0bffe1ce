"""The console's terminal driver (gcs/terminal.py): a closed terminal's SIGCONT is no resume,
and output after the terminal has gone is dropped, not queued for nobody."""

from __future__ import annotations

import signal
import threading

import pytest

from gcs.app import GcsApp
from gcs.terminal import ConsoleDriver


@pytest.fixture
def saved_signals():
    """The SIGTSTP and SIGCONT handlers a driver installs, put back after."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGTSTP, signal.SIGCONT)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)


def make_driver() -> ConsoleDriver:
    """A ConsoleDriver, not started (it needs the running event loop)."""
    return ConsoleDriver(GcsApp())


def test_the_console_runs_on_its_driver_on_linux():
    assert GcsApp().driver_class is ConsoleDriver


async def test_a_sigcont_without_a_suspend_starts_nothing(saved_signals, monkeypatch):
    """The kernel's SIGCONT beside a closed terminal's SIGHUP: Textual started application
    mode again, a second output thread while the app shut down, and mavhil up hung."""
    driver = make_driver()
    resumed = []
    monkeypatch.setattr(driver, "resume_application_mode", lambda: resumed.append(1))
    driver._sigcont_application()
    assert resumed == []
    driver._must_signal_resume = True  # Textual's SIGTSTP handler suspended it
    driver._sigcont_application()
    assert resumed == [1]


async def test_output_after_the_terminal_went_is_dropped(saved_signals):
    driver = make_driver()

    class Writer(threading.Thread):  # an output thread that ended (EIO on a closed terminal)
        got: list = []

        def run(self):
            pass

        def write(self, text):
            self.got.append(text)

    writer = Writer()
    writer.start()
    writer.join()
    driver._writer_thread = writer
    for _ in range(100):  # more than the queue holds (30): never blocks
        driver.write("\x1b[?1000l")
    assert writer.got == []

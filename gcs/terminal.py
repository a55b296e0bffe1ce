"""The console's terminal driver: Textual's Linux driver, for a terminal that can go away.

When a terminal closes (its window shut, ``tmux kill-session``) the kernel sends the program
SIGHUP *and* SIGCONT. Textual's driver takes every SIGCONT as the end of a Ctrl-Z suspend and
starts application mode again: a second output thread, while the app was shutting down on the
SIGHUP. The first thread had ended on the closed terminal's EIO, the shutdown's writes filled
the output queue nobody read, and ``mavhil up`` hung (1 run in 5) with its children stopped.

:class:`ConsoleDriver` resumes on SIGCONT only after a suspend of its own (Textual's
``_must_signal_resume``, set by its SIGTSTP handler), and drops what is written once its output
thread has ended (the terminal has gone: nobody can read it) instead of queueing it.
"""

from __future__ import annotations

from textual.drivers.linux_driver import LinuxDriver

__all__ = ["ConsoleDriver"]


class ConsoleDriver(LinuxDriver):
    """LinuxDriver for a terminal that can close under the app (module docstring)."""

    def _sigcont_application(self, *_) -> None:
        if self._must_signal_resume:  # a SIGTSTP suspended us: this SIGCONT is its end
            super()._sigcont_application()

    def write(self, data: str) -> None:
        writer = self._writer_thread
        if writer is not None and not writer.is_alive() and writer.ident is not None:
            return  # it ended (the terminal has gone): nothing can show this
        super().write(data)

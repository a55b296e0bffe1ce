"""``mavhil sitl`` built as the program builds it (sitl/cli.py) and run in a thread that every
test stops and joins: shared by the plant-link tests (tests/sitl_link) and the PX4 ones
(tests/px4hil). On the test path through pyproject's ``[tool.pytest.ini_options] pythonpath``.
"""

from __future__ import annotations

import argparse
import contextlib
import threading


def build_sitl(argv: list[str]):
    """The objects ``mavhil sitl ARGV`` runs (sitl/cli.py ``build``)."""
    from sitl import cli
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    return cli.build(cli.settings(parser.parse_args(argv)))


class Running:
    """The SitlServer of a built sitl, run in a thread; ``finish()`` stops, joins and closes it
    and re-raises whatever the thread raised."""

    def __init__(self, sitl):
        self.sitl = sitl
        self.error: BaseException | None = None
        self.stats = None
        self.thread = threading.Thread(target=self._run, name="sitl-server", daemon=True)

    def _run(self) -> None:
        try:
            self.stats = self.sitl.server.run()
        except BaseException as exc:  # noqa: BLE001  (re-raised in the test's thread)
            self.error = exc

    def start(self) -> "Running":
        self.thread.start()
        return self

    @property
    def alive(self) -> bool:
        return self.thread.is_alive()

    def wait(self, timeout: float) -> None:
        self.thread.join(timeout)

    def finish(self) -> None:
        self.sitl.server.stop()
        self.thread.join(10.0)
        self.sitl.close()
        assert not self.thread.is_alive(), "the sitl server thread did not stop"
        if self.error is not None:
            raise self.error


@contextlib.contextmanager
def sitl_running(argv: list[str], setup=None):
    """Build ``mavhil sitl ARGV``, apply ``setup(sitl)``, run it in a thread; always ended."""
    sitl = build_sitl(argv)
    try:
        if setup is not None:
            setup(sitl)
    except BaseException:
        sitl.close()
        raise
    run = Running(sitl).start()
    try:
        yield run
    finally:
        run.finish()

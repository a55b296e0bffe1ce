"""Errors that say what and where (../shared/STYLE.md, example 10)."""

from __future__ import annotations

__all__ = ["ConfigError", "LinkError"]


class ConfigError(ValueError):
    """A configuration value is wrong; names the file and the field."""

    def __init__(self, source: str, field: str, problem: str):
        self.source = source
        self.field = field
        self.problem = problem
        super().__init__(f"{source}: {field}: {problem}")

    def __reduce__(self):
        # pickled whole (a campaign's Dask worker or process pool sends it back): the default
        # would call __init__ with the message alone and fail on the other side
        return type(self), (self.source, self.field, self.problem)


class LinkError(ConnectionError):
    """A MAVLink connection could not be opened or used; names the address."""

    def __init__(self, address: str, problem: str):
        self.address = address
        self.problem = problem
        super().__init__(f"{address}: {problem}")

    def __reduce__(self):
        return type(self), (self.address, self.problem)

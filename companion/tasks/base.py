"""What every task shares: the :data:`Task` type, the wait for a link transaction, and the view
of the daemon a task has (:class:`TaskHost`)."""

from __future__ import annotations

import logging
from collections.abc import Callable, Generator
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from companion.link import CommandTransaction, CompanionLink, ParamTransaction
    from companion.profile import LandingProfile

Task = Generator[None, None, None]
"""A task: advanced by one ``next()`` per loop pass (or per frame), done at ``StopIteration``."""

log = logging.getLogger("companion.daemon")
"""The tasks log as the daemon (``companion.log`` names the logger on every line)."""


def wait_tx(tx: CommandTransaction | ParamTransaction) -> Task:
    """Yield until the transaction is done (its deadline and retries are the link's)."""
    while not tx.done:
        yield


class TaskHost(Protocol):
    """What every task reads of the daemon."""

    @property
    def link(self) -> CompanionLink: ...

    @property
    def profile(self) -> LandingProfile: ...

    @property
    def clock(self) -> Callable[[], float]:
        """The wall clock (``time.monotonic``, or a simulated one in tests)."""
        ...

    def elapsed(self, wall0: float, tel0: float, now: float | None = None) -> float:
        """Time since (wall0, tel0) on the clock the tasks wait on
        (:meth:`companion.daemon.Daemon.elapsed`)."""
        ...

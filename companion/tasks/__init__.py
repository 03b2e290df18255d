"""The daemon's tasks: generators stepped by the loop (:class:`companion.daemon.Daemon`), so that
nothing ever blocks the ticks; every wait has a deadline.

:mod:`~companion.tasks.setup` (message rates, hover thrust, required and failsafe parameters),
:mod:`~companion.tasks.engage` (offboard / guided mode and arming), :mod:`~companion.tasks.disarm`
(idle on the deck, then disarm), and :mod:`~companion.tasks.linkloss` (the rules of an
autopilot-link outage and of a takeover, which the loop consults). A task sees the daemon through
a small Protocol (:class:`~companion.tasks.base.TaskHost` and its extensions), never imports it.
"""

from companion.tasks.base import Task, TaskHost, wait_tx

__all__ = ["Task", "TaskHost", "wait_tx"]

"""Farm dispatch: the :class:`JobBook` (every rule, no Zenoh, no threads, time passed in),
the :class:`WorkerRegistry`, the content-keyed :class:`ProblemStore` and the Zenoh adapter
:class:`ZenohBackend` that carries out the book's effects."""

from folifarm.coordinator.dispatch.adapter import ZenohBackend
from folifarm.coordinator.dispatch.book import LEDGER_SIZE, JobBook
from folifarm.coordinator.dispatch.events import JobPhase, LedgerEntry
from folifarm.coordinator.dispatch.jobs import DispatchOptions
from folifarm.coordinator.dispatch.registry import WorkerRegistry
from folifarm.coordinator.dispatch.store import ProblemStore

__all__ = ["LEDGER_SIZE", "DispatchOptions", "JobBook", "JobPhase", "LedgerEntry",
           "ProblemStore", "WorkerRegistry", "ZenohBackend"]

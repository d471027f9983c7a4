"""Worker processes that end with the process that started them.

The project's process pools (the demonstrations of
:mod:`evac2d.training.imitation`, the evaluations of
:mod:`evac2d.experiments.evaluation`) spawn their workers. When the parent is
killed at once (``SIGKILL``, or ``SIGTERM`` outside a file write: its default
handler ends the process without unwinding), the workers of a plain
:class:`~concurrent.futures.ProcessPoolExecutor` go on with their job and then
wait on its queue for ever, each holding its memory (about 2 GB in a grid
cloning). :func:`process_pool` gives every worker a watchdog thread that ends
it once its parent is gone.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor

PARENT_POLL_S = 0.5
"""How often a worker's watchdog looks whether its parent is still there, in seconds."""


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes, each of which exits when this process is gone."""
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_exit_with_parent, initargs=(os.getpid(),))


def _exit_with_parent(parent: int) -> None:
    """In a worker: start a daemon thread that ends the process once ``parent`` is no longer its parent."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)  # the parent is gone: nobody waits for this worker's results

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()

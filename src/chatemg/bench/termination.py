"""How a benchmark job ends on SIGTERM (``kill``, ``scancel``, a SLURM time limit): the signal
raises :class:`Terminated` in the job, so that its run ends FAILED with the reason like any
other error, then the job ends (:func:`chatemg.bench.app.run_job`).

The job sets the handler itself (:func:`sigterm_raises`), wherever it runs: in the
``chatemg-bench`` process, or in a worker a launcher started (a joblib worker, a SLURM job,
where submitit's own handler would only log the signal).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager


class Terminated(BaseException):
    """SIGTERM (a scheduler's time limit, ``scancel``, ``kill``): the job's run ends FAILED,
    then the job ends (:func:`chatemg.bench.app.run_job`)."""


#: Set by the first SIGTERM of a job: those after it (srun passes SLURM's SIGTERM on to the job
#: again) must not cut short the first one's ending of the run. A flag, not SIG_IGN, because
#: Lightning puts the handlers it found back when a training it runs ends, this one included.
_TERMINATING = threading.Event()


def terminate(signum: int, frame: object) -> None:
    """The SIGTERM handler: raises :class:`Terminated` once a job (later signals pass)."""
    if _TERMINATING.is_set():
        return
    _TERMINATING.set()
    raise Terminated(f"terminated by signal {signal.Signals(signum).name}")


@contextmanager
def sigterm_raises() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` in the block, wherever the job runs; the handler
    before is restored after. Only the main thread can set a handler: elsewhere, nothing
    changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _TERMINATING.clear()
    before = signal.signal(signal.SIGTERM, terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)

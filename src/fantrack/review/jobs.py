"""Work a review runs in a thread (re-tracking, saving, the first tracking of a
new input), one at a time, with its progress and a way to cancel it."""
from __future__ import annotations

import threading
from dataclasses import dataclass, field

from fantrack._validation import InputError

__all__ = ["Job", "JobRunner", "Cancelled"]


class Cancelled(Exception):
    """The work was cancelled from the page before it wrote anything.

    Examples
    --------
    >>> issubclass(Cancelled, Exception)
    True
    """


@dataclass
class Job:
    """Work in a thread: re-tracking, saving, the first tracking of a new input.

    Examples
    --------
    >>> job = Job("save", total=10)
    >>> job.progress(4, 10)
    >>> job.as_dict()["done"], job.state
    (4, 'running')
    """

    kind: str
    total: int = 0
    done: int = 0
    state: str = "running"          # running, done, failed, cancelled
    message: str = ""
    cancel: threading.Event = field(default_factory=threading.Event)
    ended: threading.Event = field(default_factory=threading.Event)

    def as_dict(self):
        """What the page shows of it, JSON-ready."""
        return {"kind": self.kind, "done": self.done, "total": self.total, "state": self.state,
                "message": self.message}

    def progress(self, done, total):
        """Record ``done`` of ``total`` steps."""
        self.done, self.total = done, total

    @property
    def running(self):
        return self.state == "running"


class JobRunner:
    """Runs one :class:`Job` at a time in a daemon thread.

    ``on_failure(message)`` is called, under no lock of the runner's, when a
    job's work raises; the job then ends 'failed' with that message.

    Examples
    --------
    >>> runner = JobRunner(on_failure=print)
    >>> runner.start("count", lambda job: "counted").kind
    'count'
    >>> runner.wait().state, runner.job.message
    ('done', 'counted')
    """

    def __init__(self, on_failure):
        self.job = None
        self._on_failure = on_failure

    @property
    def busy(self):
        """Whether a job is running."""
        return self.job is not None and self.job.running

    def start(self, kind, work):
        """Run ``work(job)`` in a thread; its return value is the job's message."""
        job = Job(kind)
        self.job = job

        def run():
            try:
                job.message = work(job)
                job.state = "cancelled" if job.cancel.is_set() else "done"
            except Exception as exc:          # shown on the page; the review stays usable
                job.message = f"{kind} failed: {exc}"
                job.state = "failed"
                self._on_failure(job.message)
            finally:
                job.ended.set()
        threading.Thread(target=run, name=f"fantrack-review-{kind}", daemon=True).start()
        return job

    def wait(self, timeout=None):
        """Block until the running job ends (for scripts and tests); returns it.
        Raises TimeoutError when it runs on past ``timeout`` seconds."""
        job = self.job
        if job is not None and not job.ended.wait(timeout):
            raise TimeoutError(f"the {job.kind} is still running")
        return job

    def cancel(self):
        """Ask the running job to stop; returns it. InputError when none runs."""
        if not self.busy:
            raise InputError("no job is running")
        self.job.cancel.set()
        return self.job

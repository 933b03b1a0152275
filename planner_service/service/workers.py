"""A pool of planning processes that can be killed one at a time.

OMPL holds the GIL while it plans, so a plan runs in a worker process, never in the service's
own. Each worker is a child process (:mod:`.worker_process`) that talks pickled messages over a
socket pair. One monitor thread owns every worker: it hands queued jobs to idle
workers, reads results, kills a worker whose job has passed its deadline (the job gets TIMEOUT)
and starts a replacement, and replaces a worker that crashed (the job gets INTERNAL). A standard
``ProcessPoolExecutor`` cannot do this: one dead worker breaks the whole pool.

The planning function is named by an import path (``module:function``) and resolved inside the
worker, so a test can serve a fake planner. Workers die with the service, so no planner
outlives it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait

from balancebot.errors import BalanceBotError, ErrorCode, Problem
from balancebot.interface.plan_request import PlanRequest
from balancebot.planner_service.service.worker_process import DEFAULT_PLAN_FUNCTION

logger = logging.getLogger(__name__)

STOP_WAIT_S = 5.0
"""Seconds a worker gets to exit after being asked before it is killed."""

Outcome = dict | BalanceBotError
"""What a job ends with: the plan's JSON object, or the error to reply with."""


@dataclass(frozen=True)
class PoolStats:
    """A snapshot of the pool: its size, workers ready, workers planning now, jobs waiting and
    the workers' process ids."""

    size: int
    ready: int
    busy: int
    queued: int
    pids: tuple[int, ...]


@dataclass
class _Job:
    job_id: int
    request: PlanRequest
    deadline: float  # time.monotonic() after which the job is abandoned
    on_done: Callable[[Outcome], None]


@dataclass
class _Worker:
    process: subprocess.Popen
    conn: Connection
    ready: bool = False
    job: _Job | None = None


class WorkerPool:
    """``size`` worker processes planning with ``plan_function`` (``module:function``).

    ``submit`` may be called from any thread; each job's ``on_done`` is called exactly once, from
    the monitor thread (or at once, from the caller, when the pool refuses the job).
    """

    def __init__(
        self,
        size: int,
        plan_function: str = DEFAULT_PLAN_FUNCTION,
        *,
        max_queued: int | None = None,
    ) -> None:
        if size < 1:
            raise ValueError("a pool needs at least one worker")
        self.size = size
        self.plan_function = plan_function
        self.max_queued = max_queued if max_queued is not None else 16 * size
        self._lock = threading.RLock()
        self._queue: deque[_Job] = deque()
        self._workers: list[_Worker] = []
        self._next_id = 0
        self._accepting = True
        self._stopping = False
        self._drain_deadline = 0.0
        self._startup_error: str | None = None
        self._all_ready = threading.Event()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._thread = threading.Thread(target=self._run, name="planner-pool", daemon=True)

    def start(self, timeout: float) -> None:
        """Start the workers and wait until every one is ready; BalanceBotError if none can."""
        self._thread.start()
        if not self._all_ready.wait(timeout):
            self.shutdown(0.0)
            raise BalanceBotError.of(
                ErrorCode.INTERNAL, f"the planning workers were not ready within {timeout:g} s"
            )
        if self._startup_error is not None:
            self.shutdown(0.0)
            raise BalanceBotError.of(ErrorCode.INTERNAL, self._startup_error)

    def submit(
        self, request: PlanRequest, deadline: float, on_done: Callable[[Outcome], None]
    ) -> None:
        """Queue a job that must end by ``deadline`` (``time.monotonic()`` seconds)."""
        refusal = None
        with self._lock:
            if not self._accepting:
                refusal = _error(ErrorCode.INTERNAL, "the planning service is shutting down")
            elif len(self._queue) >= self.max_queued:
                refusal = _error(
                    ErrorCode.LIMIT_EXCEEDED,
                    f"the planning service is busy: {len(self._queue)} requests "
                    "are waiting; try again later",
                )
            else:
                self._next_id += 1
                self._queue.append(_Job(self._next_id, request, deadline, on_done))
        if refusal is not None:
            on_done(refusal)
            return
        self._wake()

    def alive(self) -> bool:
        """False once the pool has stopped, by shutdown or because workers cannot start."""
        return self._thread.is_alive()

    def stats(self) -> PoolStats:
        with self._lock:
            return PoolStats(
                size=self.size,
                ready=sum(1 for w in self._workers if w.ready),
                busy=sum(1 for w in self._workers if w.job is not None),
                queued=len(self._queue),
                pids=tuple(w.process.pid for w in self._workers),
            )

    def shutdown(self, grace_s: float) -> None:
        """Refuse new jobs, fail the queued ones, give running jobs up to ``grace_s`` seconds
        (never past their own deadlines), then stop every worker and wait for it."""
        with self._lock:
            self._accepting = False
            self._stopping = True
            self._drain_deadline = time.monotonic() + grace_s
            queued, self._queue = list(self._queue), deque()
        for job in queued:
            job.on_done(_error(ErrorCode.INTERNAL, "the planning service is shutting down"))
        self._wake()
        if self._thread.is_alive():
            self._thread.join()
        self._wake_r.close()
        self._wake_w.close()

    # --- the monitor thread -------------------------------------------------------------

    def _run(self) -> None:
        try:
            for _ in range(self.size):
                self._spawn()
            while self._step():
                pass
        finally:
            self._stop_workers()
            with self._lock:
                self._accepting = False
                queued, self._queue = list(self._queue), deque()
            self._finish([(job, _stopped_error()) for job in queued])
            self._all_ready.set()

    def _step(self) -> bool:
        """One round: hand out jobs, wait for news or the next deadline, handle it."""
        with self._lock:
            finished, handed = self._assign()
            if self._stopping and not any(w.job for w in self._workers):
                return False
        self._finish(finished)
        self._send(handed)
        with self._lock:
            timeout = self._timeout()
            conns = [w.conn for w in self._workers]
        ready = wait([*conns, self._wake_r], timeout)
        if self._wake_r in ready:
            with contextlib.suppress(BlockingIOError):
                while self._wake_r.recv(4096):
                    pass
        for worker in [w for w in self._workers if w.conn in ready]:
            self._read(worker)
        self._expire()
        return True

    def _assign(self) -> tuple[list[tuple[_Job, Outcome]], list[_Worker]]:
        """Give queued jobs to idle workers (lock held): the jobs already past their deadline
        (to fail) and the workers whose job is to be sent (by :meth:`_send`, unlocked)."""
        failed, handed = [], []
        now = time.monotonic()
        while self._queue and (
            idle := next((w for w in self._workers if w.ready and w.job is None), None)
        ):
            job = self._queue.popleft()
            if job.deadline <= now:
                failed.append((job, _timeout_error(job)))
                continue
            idle.job = job
            handed.append(idle)
        return failed, handed

    def _send(self, handed: list[_Worker]) -> None:
        """Send each worker its job, without the lock: a pickle of up to 1 MiB must not keep
        health (:meth:`stats`) or :meth:`submit` waiting."""
        for worker in handed:
            try:
                worker.conn.send((worker.job.job_id, worker.job.request))
            except (OSError, ValueError):
                with self._lock:  # never started: it may run on another worker
                    job, worker.job = worker.job, None
                    self._queue.appendleft(job)
                self._replace(worker)

    def _timeout(self) -> float | None:
        deadlines = [w.job.deadline for w in self._workers if w.job is not None]
        deadlines += [job.deadline for job in self._queue]
        if self._stopping:
            deadlines.append(self._drain_deadline)
        if not deadlines:
            return None
        return max(0.0, min(deadlines) - time.monotonic())

    def _read(self, worker: _Worker) -> None:
        try:
            message = worker.conn.recv()
        except (EOFError, OSError):
            message = None
        if message is None:
            self._crashed(worker)
            return
        kind = message[0]
        if kind == "ready":
            worker.ready = True
            if all(w.ready for w in self._workers):
                self._all_ready.set()
        elif kind == "fatal":
            self._startup_error = message[1]
            self._stopping = True
            self._all_ready.set()
        elif worker.job is not None and message[1] == worker.job.job_id:
            job, worker.job = worker.job, None
            self._finish([(job, _outcome(message))])
            self._wake()  # the worker is idle again: hand it the next job

    def _crashed(self, worker: _Worker) -> None:
        job = worker.job
        # Its connection is gone, so it is done for whatever it still does: kill it rather
        # than wait for it (the monitor serves every other worker). A process that had already
        # exited keeps its own status; one still running shows the kill (-9).
        _kill(worker)
        how = f"exit status {worker.process.returncode}"
        if not worker.ready:
            # Replacing a worker that cannot even start would loop forever: stop instead.
            self._startup_error = f"a planning worker stopped before it was ready ({how})"
            self._stopping = True
            self._all_ready.set()
        message = f"the planning worker crashed ({how}) while planning"
        self._replace(worker, [(job, _error(ErrorCode.INTERNAL, message))] if job else [])

    def _expire(self) -> None:
        now = time.monotonic()
        draining = self._stopping and now >= self._drain_deadline
        late = [
            w for w in self._workers if w.job is not None and (draining or w.job.deadline <= now)
        ]
        for worker in late:
            job, worker.job = worker.job, None
            ended = _timeout_error(job) if job.deadline <= now else _stopped_error()
            self._replace(worker, [(job, ended)])
        with self._lock:
            expired = [job for job in self._queue if job.deadline <= now]
            for job in expired:
                self._queue.remove(job)
        self._finish([(job, _timeout_error(job)) for job in expired])

    def _spawn(self) -> None:
        parent, child = socket.socketpair()
        command = [
            sys.executable,
            "-m",
            "balancebot.planner_service.service.worker_process",
            "--fd",
            str(child.fileno()),
            "--parent",
            str(os.getpid()),
            "--plan-function",
            self.plan_function,
        ]
        # A planner's prints go to our stderr (fd 2): stdout is kept for machine output.
        process = subprocess.Popen(
            command, stdin=subprocess.DEVNULL, stdout=2, pass_fds=(child.fileno(),)
        )
        child.close()
        worker = _Worker(process, Connection(parent.detach()))
        with self._lock:
            self._workers.append(worker)

    def _replace(self, worker: _Worker, ended: Iterable[tuple[_Job, Outcome]] = ()) -> None:
        """Kill ``worker``, answer the ``ended`` jobs, and, unless the pool is stopping, start
        another worker in its place (after the answers, which must not wait for it)."""
        _kill(worker)
        with self._lock:
            self._workers.remove(worker)
        self._finish(list(ended))
        if not self._stopping:
            self._spawn()

    def _stop_workers(self) -> None:
        with self._lock:
            workers, self._workers = list(self._workers), []
        for worker in workers:
            with contextlib.suppress(OSError, ValueError):
                worker.conn.send(None)
        deadline = time.monotonic() + STOP_WAIT_S
        for worker in workers:
            with contextlib.suppress(subprocess.TimeoutExpired):
                worker.process.wait(max(0.0, deadline - time.monotonic()))
            _kill(worker)
            if worker.job is not None:
                self._finish([(worker.job, _stopped_error())])

    def _finish(self, done: list[tuple[_Job, Outcome]]) -> None:
        for job, outcome in done:
            try:
                job.on_done(outcome)
            except Exception as exc:  # a reply that cannot be sent must not stop the pool
                logger.error("balancebot serve: could not answer a request: %s", exc)

    def _wake(self) -> None:
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")


def _kill(worker: _Worker) -> None:
    with contextlib.suppress(OSError):
        worker.process.kill()
    worker.process.wait()
    worker.conn.close()


def _error(code: ErrorCode, message: str) -> BalanceBotError:
    return BalanceBotError.of(code, message)


def _stopped_error() -> BalanceBotError:
    return _error(ErrorCode.INTERNAL, "the planning service stopped before this plan was done")


def _timeout_error(job: _Job) -> BalanceBotError:
    return _error(
        ErrorCode.TIMEOUT,
        f"planning did not finish within the request's time limit "
        f"of {job.request.time_limit_s:g} s",
    )


def _outcome(message: tuple) -> Outcome:
    _, _, status, body = message
    if status == "ok":
        return body
    return BalanceBotError([Problem(ErrorCode(p["code"]), p["message"], p["field"]) for p in body])

"""One thread for every pybullet call of the sim node: the thread that created the client and its EGL context.

EGL renders only in the thread where its context is current (from any other thread the frames come out
empty), and the pybullet client is not thread-safe anyway. The node's main thread owns the client and
serves the queue; executor threads hand it work with :meth:`SimThread.call` and wait. No ROS import.
"""
from __future__ import annotations

import queue
import threading
from concurrent.futures import Future
from typing import Callable, TypeVar

T = TypeVar("T")


class SimThread:
    """Runs callables on the thread that constructed it (``serve`` must then run there)."""

    def __init__(self):
        self.owner = threading.current_thread()
        self.jobs: queue.SimpleQueue = queue.SimpleQueue()

    def call(self, fn: Callable[..., T], *args) -> T:
        """``fn(*args)`` on the owner thread, directly when already there; its exception is raised here."""
        if threading.current_thread() is self.owner:
            return fn(*args)
        future: Future = Future()
        self.jobs.put((future, fn, args))
        return future.result()

    def serve(self, keep_going: Callable[[], bool], poll_s: float = 0.1) -> None:
        """Run queued calls on the owner thread while ``keep_going()``; checks it at least every ``poll_s``."""
        while keep_going():
            try:
                future, fn, args = self.jobs.get(timeout=poll_s)
            except queue.Empty:
                continue
            try:
                future.set_result(fn(*args))
            except BaseException as error:  # handed to the waiting caller, which raises it
                future.set_exception(error)

"""The sim node's SimThread: work handed over from other threads runs on the owner thread, errors come back."""
import threading

import pytest

from tapnet_sim.nodes.sim_thread import SimThread


def test_sim_thread__calls_from_other_threads_run_on_the_owner_and_raise_there():
    sim, stop, seen = SimThread(), threading.Event(), {}

    def worker():
        seen["ran_on"] = sim.call(threading.current_thread)
        with pytest.raises(ZeroDivisionError):
            sim.call(lambda: 1 / 0)
        seen["after_error"] = sim.call(lambda a, b: a + b, 2, 3)
        stop.set()

    thread = threading.Thread(target=worker)
    thread.start()
    sim.serve(lambda: not stop.is_set() and thread.is_alive(), poll_s=0.01)
    thread.join(timeout=5)
    assert seen == {"ran_on": threading.main_thread(), "after_error": 5}


def test_sim_thread__a_call_on_the_owner_thread_runs_at_once():
    assert SimThread().call(threading.current_thread) is threading.current_thread()

"""Ctrl-C stops only the call it interrupts: every long call into the core has its own
cancellation token, so a KeyboardInterrupt of a call in the main thread leaves a long
call running in another thread to complete, with its full result."""

from __future__ import annotations

import signal
import threading
import time
from typing import Any, Callable

import numpy as np
import pytest

from uuv_gym import _core, vector


def interrupt_main_call_while(other: Callable[[], Any]) -> tuple[Any, float, float]:
    """Runs ``other`` in a thread, then a long ``simulate`` in the main thread that SIGINT
    interrupts 0.3 s in; returns ``other``'s result, when the signal was sent and when
    ``other`` returned."""
    assert threading.current_thread() is threading.main_thread()
    main = threading.main_thread().ident
    assert main is not None
    result: dict[str, Any] = {}

    def run() -> None:
        try:
            result["value"] = other()
        except BaseException as e:  # noqa: BLE001 - reported below
            result["error"] = e
        result["end"] = time.perf_counter()

    worker = threading.Thread(target=run)
    worker.start()
    time.sleep(0.1)  # the other call is under way
    sent: list[float] = []

    def fire() -> None:
        sent.append(time.perf_counter())
        signal.pthread_kill(main, signal.SIGINT)

    timer = threading.Timer(0.3, fire)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            _core.simulate("paper-line", "opsmc_do", t_final=1e6, record=False)
            time.sleep(5)  # let the signal arrive, then fail below
    finally:
        timer.cancel()
    worker.join()
    assert sent, "the main call ended before the signal"
    assert "error" not in result, f"the other thread's call raised {result['error']!r}"
    return result["value"], sent[0], result["end"]


def test_ctrl_c_in_main_thread_leaves_another_threads_simulate_running() -> None:
    def other() -> dict[str, Any]:
        return _core.simulate("paper-line", "opsmc_do", t_final=3000.0, n_sub=500, record=False)

    r, sent, end = interrupt_main_call_while(other)
    assert end > sent, "the other call ended before the signal: no overlap was tested"
    assert r["t_end"] == 3000.0 and not r["diverged"]


def test_ctrl_c_in_main_thread_leaves_another_threads_env_step_running() -> None:
    env = vector.TrackResidualVectorEnv(
        4, num_threads=1, decision_period=1000.0, n_sub=200, scenario="paper-line"
    )
    env.reset(seed=0)
    r, sent, end = interrupt_main_call_while(lambda: env.step(np.zeros((4, 3), np.float32)))
    assert end > sent, "the step ended before the signal: no overlap was tested"
    _, _, _, _, info = r
    assert np.all(info["t"] == 1000.0)
    # The batch was not interrupted: it steps on without a reset.
    env.step(np.zeros((4, 3), np.float32))
    env.close()

"""Smoke test: the native module imports and a short paper run completes."""

import uuv_gym


def test_short_paper_run() -> None:
    r = uuv_gym.simulate("paper-line", "opsmc_do", t_final=1.0)
    assert r.state.shape == (10, 8)
    assert not r.diverged

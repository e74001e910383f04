"""Shared pytest set-up: SB3's default logger folder goes to the session's temporary
folder, so no test leaves ``SB3-<date>`` folders in the system's temporary folder."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def _sb3_logdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("sb3-log")


@pytest.fixture(autouse=True)
def _sb3_logs_in_tmp(_sb3_logdir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SB3_LOGDIR", str(_sb3_logdir))

"""Static typing: the hand-written stub ``uuv_gym/_core.pyi`` matches the native module
(mypy's stubtest), and the package type-checks under ``mypy.ini``."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("mypy") is None, reason="mypy is not installed"
)


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    # Keep the test independent of a MYPYPATH or config the caller may have set.
    env.pop("MYPYPATH", None)
    env.pop("MYPY_CONFIG_FILE_DIR", None)
    return subprocess.run(
        [sys.executable, "-m", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_stub_file_exists() -> None:
    assert (ROOT / "uuv_gym" / "_core.pyi").is_file()
    assert (ROOT / "uuv_gym" / "py.typed").is_file()


def test_stubtest_core() -> None:
    """Every name, signature and default of uuv_gym._core agrees with _core.pyi."""
    p = _run("mypy.stubtest", "uuv_gym._core", "--mypy-config-file", "mypy.ini")
    assert p.returncode == 0, f"stubtest failed:\n{p.stdout}\n{p.stderr}"


def test_mypy_package() -> None:
    """`python -m mypy uuv_gym` passes with the project's mypy.ini."""
    p = _run("mypy", "--config-file", "mypy.ini", "uuv_gym")
    assert p.returncode == 0, f"mypy uuv_gym failed:\n{p.stdout}\n{p.stderr}"

"""The report toolkit shared by every subcommand.

* :class:`UserError`: an error the user can fix (a bad argument, a file that cannot be
  read or written); the command line prints it as one line on stderr and exits with 2.
* Numbers: :func:`finite_or_none`, :func:`percent_change`, :func:`fmt_g`, :func:`fmt_e`,
  :func:`fmt_pct`, :func:`fmt_pct2`.
* Text: :func:`markdown_table`, :func:`csv_text`, :func:`json_text`.
* Files: :func:`atomic_write` (one file) and :class:`OutputDir` (a set of files that
  appear together or not at all). Both write to a temporary name in the destination
  directory, ``fsync`` and ``os.replace``, so an interrupted or failed command never
  leaves a partial file that looks complete.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import re
import shutil
import signal
import tempfile
import threading
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any, Iterable, Iterator, Optional, Sequence, TextIO, Union

__all__ = [
    "OutputDir",
    "UserError",
    "atomic_write",
    "progress_bar",
    "csv_text",
    "deferred_sigint",
    "finite_or_none",
    "fmt_e",
    "fmt_g",
    "fmt_pct",
    "fmt_pct2",
    "json_text",
    "markdown_table",
    "one_line",
    "percent_change",
]


class UserError(ValueError):
    """An error in what the user gave (argument, input file, output folder).

    A ``ValueError``, as every configuration error of the package. The command line
    prints ``uuv-gym <command>: error: <message>`` on one line of
    stderr and exits with status 2, without a traceback.
    """


def one_line(text: object, limit: int = 400) -> str:
    """``text`` on one line (whitespace runs collapsed), cut to about ``limit`` characters.

    Parameters
    ----------
    text : object
        Message (converted with ``str``).
    limit : int
        Maximum length; longer messages end in ``...``.
    """
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


def os_reason(exc: OSError) -> str:
    """The reason of an ``OSError`` without its file name (``Permission denied``)."""
    return exc.strerror or type(exc).__name__


# -- numbers -----------------------------------------------------------------------------


def finite_or_none(x: Optional[float]) -> Optional[float]:
    """``float(x)`` if it is finite, else ``None`` (JSON has no inf or NaN)."""
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def percent_change(new: Optional[float], base: Optional[float]) -> Optional[float]:
    """Relative change ``(new - base) / base * 100`` [%].

    Returns
    -------
    float or None
        ``None`` when either value is ``None``, ``base`` is 0 or the change is not finite.
    """
    if new is None or base is None or base == 0.0:
        return None
    return finite_or_none((new - base) / base * 100.0)


def fmt_g(v: Optional[float]) -> str:
    """Four significant digits, compact exponent (``1.633e4``, ``512.3``); ``-`` for None."""
    if v is None:
        return "-"
    text = f"{v:.4g}"
    text = re.sub(r"e\+0*(\d)", r"e\1", text)
    return re.sub(r"e-0*(\d)", r"e-\1", text)


def fmt_e(v: Optional[float], digits: int = 4) -> str:
    """Scientific notation with ``digits`` significant digits (``3.050e4``); ``0`` for
    zero; ``-`` for None or a non-finite value."""
    if v is None or not math.isfinite(v):
        return "-"
    if v == 0.0:
        return "0"
    mantissa, exponent = f"{v:.{digits - 1}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def fmt_pct(v: Optional[float]) -> str:
    """A change in per cent with one decimal (``+3.2 %``), :func:`fmt_g` beyond 1e4;
    ``-`` for None."""
    if v is None:
        return "-"
    if abs(v) < 1e4:
        return f"{v:+.1f} %"
    return ("+" if v > 0 else "") + fmt_g(v) + " %"


def fmt_pct2(v: Optional[float]) -> str:
    """A change in per cent with two decimals and no unit (``-15.98``); ``n/a`` for None."""
    return "n/a" if v is None else f"{v:+.2f}"


# -- text --------------------------------------------------------------------------------


def markdown_table(head: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """The lines of a Markdown table (header, rule, one line per row)."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def csv_text(
    header: Sequence[str], rows: Iterable[Sequence[Any]], lineterminator: str = "\r\n"
) -> str:
    """CSV text (``csv`` module quoting; ``None`` is written as an empty cell)."""
    buf = io.StringIO(newline="")
    w = csv.writer(buf, lineterminator=lineterminator)
    w.writerow(header)
    for r in rows:
        w.writerow(["" if v is None else v for v in r])
    return buf.getvalue()


def json_text(obj: Any, allow_nan: bool = False, **kw: Any) -> str:
    """``obj`` as indented JSON with a final newline (no NaN or inf by default)."""
    return json.dumps(obj, indent=2, allow_nan=allow_nan, **kw) + "\n"


# -- files -------------------------------------------------------------------------------


@contextlib.contextmanager
def deferred_sigint() -> Iterator[None]:
    """Hold Ctrl-C (SIGINT) off during a short critical section, then raise it.

    Outside the main thread this does nothing (signals only reach the main thread).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []

    def handler(signum: int, frame: Optional[FrameType]) -> None:
        caught.append(signum)

    old = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if caught:
        raise KeyboardInterrupt


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. a platform without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def atomic_write(path: Union[str, Path], data: Union[str, bytes], option: str = "") -> Path:
    """Write ``data`` to ``path`` atomically: a temporary file in the same directory,
    ``fsync``, ``os.replace``.

    Parameters
    ----------
    path : str or Path
        Destination (its directory is created if missing).
    data : str or bytes
        Content (text is encoded as UTF-8).
    option : str
        Name of the option that gave the path (for the error message), e.g. ``--out``.

    Raises
    ------
    UserError
        If the file cannot be written (nothing is left behind).
    """
    p = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    what = f"{option} {p}" if option else str(p)
    tmp: Optional[str] = None
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        with deferred_sigint():
            os.replace(tmp, p)
            tmp = None
        _fsync_dir(p.parent)
    except OSError as exc:
        raise UserError(f"cannot write {what}: {os_reason(exc)}") from None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    return p


class OutputDir:
    """Output files that appear in a folder together, or not at all.

    Files are written into a hidden staging folder inside the destination (the same
    file system), and :meth:`commit` fsyncs them and moves them in with ``os.replace``
    (a failure part-way puts the previous files back). Leaving the ``with`` block by an
    exception (an error, Ctrl-C) removes the staging folder and keeps the destination as
    it was.

    Parameters
    ----------
    path : str or Path
        Destination folder (created if missing).
    option : str
        Name of the option that gave it, for error messages (default ``--out``).

    Raises
    ------
    UserError
        If the folder cannot be created or written.

    Examples
    --------
    >>> with OutputDir(tmp) as out:  # doctest: +SKIP
    ...     out.write_text("results.json", text)
    ...     fig.savefig(out.path("plot.png"))
    ...     written = out.commit()
    """

    def __init__(self, path: Union[str, Path], option: str = "--out") -> None:
        self.dest = Path(path)
        self.option = option
        self._names: list[str] = []
        try:
            if self.dest.exists() and not self.dest.is_dir():
                raise UserError(f"cannot write to {option} {self.dest}: not a directory")
            self.dest.mkdir(parents=True, exist_ok=True)
            self.stage = Path(tempfile.mkdtemp(prefix=".uuv-gym-staging-", dir=self.dest))
        except OSError as exc:
            raise UserError(
                f"cannot write to {option} {self.dest}: {os_reason(exc)}"
            ) from None
        self._open = True

    def __enter__(self) -> "OutputDir":
        return self

    def __exit__(
        self,
        exc_type: Optional[type[BaseException]],
        exc: Optional[BaseException],
        tb: Optional[TracebackType],
    ) -> None:
        self.discard()

    def error(self, name: str, exc: OSError) -> UserError:
        """The :class:`UserError` for output file ``name`` that could not be written."""
        return UserError(
            f"cannot write {name} in {self.option} {self.dest}: {os_reason(exc)}"
        )

    def path(self, name: str) -> Path:
        """The staging path of output file ``name`` (for writers that take a path, such
        as ``Figure.savefig``); it is moved in by :meth:`commit`."""
        if not self._open:
            raise RuntimeError("OutputDir is closed")
        if name not in self._names:
            self._names.append(name)
        return self.stage / name

    def write_text(self, name: str, text: str) -> Path:
        """Stage ``name`` with UTF-8 ``text``."""
        return self.write_bytes(name, text.encode("utf-8"))

    def write_bytes(self, name: str, data: bytes) -> Path:
        """Stage ``name`` with ``data``.

        Raises
        ------
        UserError
            If the staging file cannot be written.
        """
        p = self.path(name)
        try:
            p.write_bytes(data)
        except OSError as exc:
            raise self.error(name, exc) from None
        return self.dest / name

    def commit(self) -> list[Path]:
        """Move every staged file into the destination.

        Returns
        -------
        list of Path
            The destination paths, in the order the files were staged.

        Raises
        ------
        UserError
            If a file cannot be moved in (then none of the staged files is, and the
            destination's previous files are restored).
        """
        names = [n for n in self._names if (self.stage / n).is_file()]
        for n in names:
            target = self.dest / n
            if target.is_dir():
                raise UserError(
                    f"cannot write {n} in {self.option} {self.dest}: a directory of that "
                    "name is in the way"
                )
        try:
            for n in names:
                _fsync_file(self.stage / n)
        except OSError as exc:
            raise self.error(n, exc) from None
        backup = self.stage / ".previous"
        n = ""
        done: list[tuple[str, bool]] = []  # (name, had a previous file)
        with deferred_sigint():
            try:
                backup.mkdir()
                for n in names:
                    target = self.dest / n
                    had = os.path.lexists(target)
                    if had:
                        os.replace(target, backup / n)
                    done.append((n, had))
                    os.replace(self.stage / n, target)
            except OSError as exc:
                for m, had in reversed(done):
                    with contextlib.suppress(OSError):
                        if had:
                            os.replace(backup / m, self.dest / m)
                        elif os.path.lexists(self.dest / m):
                            os.unlink(self.dest / m)
                raise self.error(n, exc) from None
            _fsync_dir(self.dest)
        self.discard()
        return [self.dest / n for n in names]

    def discard(self) -> None:
        """Remove the staging folder (and anything staged but not committed)."""
        if self._open:
            self._open = False
            shutil.rmtree(self.stage, ignore_errors=True)


def progress_bar(total: int, stream: Optional[TextIO], unit: str) -> Any:
    """A tqdm bar over ``total`` ``unit`` on ``stream``.

    Parameters
    ----------
    total : int
        Expected count.
    stream : file or None
        Where the bar is drawn; ``None`` gives no bar.
    unit : str
        Unit label, e.g. ``" decisions"``.

    Returns
    -------
    tqdm or None
        ``None`` without a stream or without tqdm (a dependency of the package; an
        installation without it runs with the commands' timing lines only).
    """
    if stream is None:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, file=stream, unit=unit, unit_scale=True, mininterval=0.1,
                dynamic_ncols=True, leave=True)

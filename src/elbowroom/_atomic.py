"""Atomic file outputs: write to a temporary file in the same folder, then rename.

Every writer of elbowroom (NPZ, CSV, JSON, PNG, MP4/GIF, HTML) goes through
:func:`atomic_path`: the content goes to ``.<name>.<random>.part<suffix>`` beside the
target (same file system, so :func:`os.replace` is atomic on POSIX and Windows) and is
renamed over the target only when complete. An exception, ``KeyboardInterrupt``
included, removes the temporary file: a reader never sees a half-written file under
the final name, and a previous version stays intact.

:func:`stage_run` applies the same idea to a whole run folder (``reproduce``,
``simulate``): the new files are written into a hidden staging folder inside it and
moved into place only once all are complete, ``summary.json`` last, with Ctrl-C held
during those renames; stale files of the previous run (listed in its
``summary.json``) are removed afterwards.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

from .errors import InputError

__all__ = ["STAGING_PREFIX", "atomic_path", "stage_run", "write_bytes", "write_text"]

#: Hidden staging folders of unfinished runs start with this (removed when found).
STAGING_PREFIX = ".elbowroom-staging-"
#: The file that lists a run's outputs (key ``outputs``).
SUMMARY = "summary.json"


def _commit(tmp: Path, path: Path) -> None:
    """Rename the complete temporary file over the target (one place, for the tests)."""
    os.replace(tmp, path)


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed to ``path`` on success.

    The temporary name keeps the suffix (writers that choose the format by it, such
    as matplotlib, numpy and imageio, keep working). On any exception the temporary
    file is removed and the exception propagates; ``path`` is untouched.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with atomic_path(d / "a.txt") as tmp:
    ...     _ = tmp.write_text("complete")
    >>> (d / "a.txt").read_text(), sorted(p.name for p in d.iterdir())
    ('complete', ['a.txt'])
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Not tempfile.mkstemp: its files are mode 0600; this one gets the usual 0666 & ~umask.
    while True:
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.part{path.suffix}"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:  # pragma: no cover - 48 random bits
            continue
    try:
        yield tmp
        _commit(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically; returns ``Path(path)``."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding=encoding)
    return Path(path)


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``Path(path)``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """Defer Ctrl-C (SIGINT) until the block ends (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda sig, frame: pending.append(sig))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if pending:
            raise KeyboardInterrupt


def previous_outputs(out: Path) -> list[str]:
    """File names the folder's ``summary.json`` lists as its run's outputs (plain names)."""
    try:
        listed = json.loads((out / SUMMARY).read_text(encoding="utf-8")).get("outputs", [])
    except (OSError, ValueError, AttributeError):
        return []
    if not isinstance(listed, list):
        return []
    # Only plain names inside the folder: a tampered summary must not delete elsewhere.
    return [n for n in listed if isinstance(n, str) and n and Path(n).name == n and n != ".."]


def check_run_folder(
    out,
    overwrite: bool,
    replaces: str = "files the previous run's summary.json lists are removed",
) -> None:
    """Refuse a non-empty output folder unless ``overwrite`` (the user's files are safe);
    ``replaces`` says in the error what ``--overwrite`` does to the folder.

    Raises
    ------
    InputError
        ``--out`` names a file, or a non-empty folder and ``overwrite`` is false.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {str(out)!r} is a file, expected a folder")
    if out.is_dir() and not overwrite:
        entries = [p for p in out.iterdir() if not p.name.startswith(STAGING_PREFIX)]
        if entries:
            what = "a previous run" if (out / SUMMARY).is_file() else f"{len(entries)} entries"
            raise InputError(
                f"--out: {str(out)!r} is not empty ({what}); pass --overwrite to replace the"
                f" run in it ({replaces}), or choose another folder"
            )


def _alive(name: str) -> bool:
    """Whether the process that made the staging folder ``name`` still runs."""
    try:
        pid = int(name[len(STAGING_PREFIX) :].split("-", 1)[0])
        os.kill(pid, 0)
    except (ValueError, ProcessLookupError):
        return False
    except OSError:  # e.g. PermissionError: it exists (another user's)
        return True
    return True


@contextlib.contextmanager
def stage_run(out) -> Iterator[Path]:
    """A staging folder for a run's outputs, moved into ``out`` when the block succeeds.

    Yields the staging folder (hidden, inside ``out``). On success every file in it is
    renamed into ``out`` (``summary.json`` last, Ctrl-C held meanwhile), then the files
    the previous ``summary.json`` listed that the new run did not write are removed.
    On an exception (``KeyboardInterrupt`` included) the staging folder is removed and
    ``out`` keeps the previous run exactly.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob(STAGING_PREFIX + "*"):  # left by a killed run: never complete
        if not _alive(old.name):  # another run writing into the same folder keeps its own
            shutil.rmtree(old, ignore_errors=True)
    stage = Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{os.getpid()}-", dir=out))
    try:
        yield stage
        with _sigint_held():
            stale = set(previous_outputs(out))
            new = sorted(p.name for p in stage.iterdir() if p.is_file())
            for name in sorted(new, key=lambda n: n == SUMMARY):  # summary.json last
                os.replace(stage / name, out / name)
            for name in sorted(stale - set(new)):
                target = out / name
                if target.is_file() and not target.is_symlink():
                    target.unlink()
    finally:
        shutil.rmtree(stage, ignore_errors=True)

"""The one way pilc writes a file that must survive a crash: :func:`~pilc.results.atomic.atomic_write`.

The content goes to a temporary file in the target's folder (named
``.tmp-<pid>-<name>``, so it keeps the target's suffix and no reader that
looks for the target's name sees it), which is flushed and ``fsync``-ed,
then renamed over the target (atomic on POSIX and Windows), and the folder
is ``fsync``-ed so that the rename itself is on disk. A reader therefore sees
the old file or the new one, whole, never a mix, and a process killed at any
moment leaves at most a stale temporary file, which :func:`remove_temporaries`
deletes when the folder is opened again.

Every results writer uses it: :func:`pilc.results.io.save`,
:meth:`pilc.harness.experiment.ExperimentResult.save` (``summary.json``), the
machine trial log (:mod:`pilc.machine.trial_log`), the sweep store and its
parts (:mod:`pilc.sweeps.store`) and :meth:`pilc.robust.RobustDesign.save`.
"""

import os
from pathlib import Path

__all__ = ["atomic_write", "remove_temporaries", "TEMPORARY_PREFIX"]

TEMPORARY_PREFIX = ".tmp-"
"""Names of temporary files start with this (then the writer's process id and the target's name)."""


def _fsync_file(path):
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())


def _fsync_folder(folder):
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without folder descriptors (Windows)
        return
    try:
        os.fsync(descriptor)
    except OSError:  # pragma: no cover - file systems that refuse to sync a folder
        pass
    finally:
        os.close(descriptor)


def atomic_write(path, content):
    """Replace ``path`` with ``content`` so that a crash leaves the old file or the new one, whole.

    Parameters
    ----------
    path : str or pathlib.Path
        The target; its folder must exist.
    content : str, bytes or callable
        The text (UTF-8) or bytes to write, or ``write(temporary_path)``, a
        function that writes the file at the path it is given (a path with
        the target's suffix, for writers that choose the format by it).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    OSError
        If writing fails; the target is then unchanged and the temporary
        file removed.
    """
    path = Path(path)
    folder = path.parent
    temporary = folder / f"{TEMPORARY_PREFIX}{os.getpid()}-{path.name}"
    try:
        if callable(content):
            content(temporary)
            _fsync_file(temporary)
        else:
            data = content.encode("utf-8") if isinstance(content, str) else bytes(content)
            # O_NOFOLLOW: a symbolic link planted at the temporary name is refused (ELOOP), not written through.
            descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0),
                                 0o666)
            with open(descriptor, "wb") as handle:
                handle.write(data)
                handle.flush()
                os.fsync(handle.fileno())
        os.replace(temporary, path)
    finally:
        try:
            temporary.unlink()
        except FileNotFoundError:
            pass
    _fsync_folder(folder)
    return path


def remove_temporaries(folder, name="*"):
    """Delete the temporary files a killed :func:`atomic_write` left in ``folder`` (of target ``name``).

    Parameters
    ----------
    folder : str or pathlib.Path
    name : str
        The target's file name, or a glob pattern of names (default: every
        target).

    Returns
    -------
    list of pathlib.Path
        The files removed.
    """
    pattern = f"{TEMPORARY_PREFIX}*" if name == "*" else f"{TEMPORARY_PREFIX}*-{name}"
    removed = []
    for stale in Path(folder).glob(pattern):
        stale.unlink(missing_ok=True)
        removed.append(stale)
    return removed

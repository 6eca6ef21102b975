"""Output folders and files that never lose what a user had.

Every command that writes (``simulate --out``, ``campaign``, ``study``, ``reproduce``,
``animate``) goes through this module:

1. :func:`check_target` validates the path before anything runs: not empty, not a file
   where a folder is wanted (or a folder where a file is wanted), no file among its
   parents, and no output of an earlier run in the way unless ``overwrite`` (the command's
   ``--overwrite``) says it may be replaced.
2. :class:`StagedDir` / :class:`StagedFile` create a fresh temporary folder or file
   *beside* the target (in its nearest existing ancestor, so on the same filesystem);
   creating it is the writability test, and an OSError becomes one line.  The run writes
   there.
3. ``commit()`` moves the result into place at the end: the whole folder with one
   ``os.rename`` when the target does not exist yet, else entry by entry with
   ``os.replace``, so that files in the target that this run does not write are never
   touched.  Leaving the context without ``commit()`` (bad input found late, an exception,
   Ctrl-C) removes the temporary folder or file: a refused run leaves nothing behind.

With ``overwrite``, the entries a command *owns* (the names it writes, given by the
caller) that this run did not produce again are removed too, so that no stale output of
an earlier run outlives the new one; entries the command does not own are never touched.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from .errors import InputError

#: Prefix of the temporary folders and files (hidden, beside the target).
STAGE_TAG = "antiswing-tmp"


def _show(path) -> str:
    """A path for an error message, capped at about 80 characters."""
    text = str(path)
    return text if len(text) <= 80 else text[:38] + "..." + text[-38:]


def _reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def target_path(text, flag: str) -> Path:
    """``text`` as a Path, refusing an empty or NUL-containing value (one line)."""
    if text is None or not str(text).strip():
        raise InputError(f"{flag} = {str(text or '')!r}: must name a path (it is empty)")
    if "\0" in str(text):
        raise InputError(f"{flag} = {_show(str(text))!r}: contains a NUL character")
    return Path(text)


def nearest_existing(path: Path, flag: str) -> Path:
    """The nearest existing ancestor of ``path`` (a folder; a file there is refused).

    Taken on the absolute path, so that the ancestor of ``.`` is the real parent."""
    anc = Path(os.path.abspath(path)).parent
    while True:
        try:
            exists = anc.exists()
        except OSError as exc:
            raise InputError(f"{flag} = '{_show(path)}': cannot be used ({_reason(exc)})"
                             ) from None
        if exists:
            break
        if anc == anc.parent:
            break
        anc = anc.parent
    if not anc.is_dir():
        shown = anc if Path(path).is_absolute() else os.path.relpath(anc)
        raise InputError(f"{flag} = '{_show(path)}': '{_show(shown)}' is a file, not a folder")
    return anc


def check_target(path, flag: str, kind: str = "dir", owned: dict | None = None,
                 overwrite: bool = False) -> Path:
    """Validate an output target before anything is computed or written.

    Parameters
    ----------
    path : path-like or str
        The target (a folder for ``kind="dir"``, a file for ``kind="file"``).
    flag : str
        The command-line flag, for the messages (``--out``).
    kind : {"dir", "file"}
    owned : dict, optional
        For a folder: ``name -> "file" | "dir"`` of the entries the command writes in it
        (the outputs an earlier run of it may have left).
    overwrite : bool
        Whether earlier outputs may be replaced.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        One line naming the flag, the path and what is wrong.
    """
    p = target_path(path, flag)
    nearest_existing(p, flag)
    if p.is_symlink() and not p.exists():
        raise InputError(f"{flag} = '{_show(p)}': is a broken symbolic link")
    if kind == "file":
        if p.is_dir():
            raise InputError(f"{flag} = '{_show(p)}': is a folder; give a file name")
        if p.exists() and not overwrite:
            raise InputError(f"{flag} = '{_show(p)}': the file exists (an earlier result?); "
                             "pass --overwrite to replace it, or choose another name")
        return p
    if p.exists() and not p.is_dir():
        raise InputError(f"{flag} = '{_show(p)}': is a file, not a folder")
    if p.is_dir() and owned:
        found = []
        for name, what in owned.items():
            q = p / name
            if q.is_symlink() or q.exists():
                if (what == "dir") != q.is_dir():
                    want = "a folder" if what == "dir" else "a file"
                    raise InputError(f"{flag} = '{_show(p)}': '{name}' is in the way (this "
                                     f"command writes {want} there)")
                found.append(name)
        if found and not overwrite:
            names = ", ".join(found[:3]) + (f" and {len(found) - 3} more" if len(found) > 3
                                             else "")
            raise InputError(f"{flag} = '{_show(p)}': holds the results of an earlier run "
                             f"({names}); pass --overwrite to replace them, or choose "
                             f"another {flag}")
    return p


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


class StagedDir:
    """A fresh temporary folder beside ``target``, moved into place by :meth:`commit`.

    Use as a context manager (``with StagedDir(...) as stage: ... stage.commit()``); the
    folder is :attr:`path`.  Leaving without commit removes it.

    Parameters
    ----------
    target : path-like
        Validated by :func:`check_target` (call it first, before any work).
    flag : str
        For the messages.
    owned : dict, optional
        As in :func:`check_target`: with ``overwrite``, the owned entries that this run
        did not write are removed from the target at commit.
    overwrite : bool
        Replace existing entries of the same name at commit (else one is an error).
    name : str, optional
        A fixed name for the temporary folder (created exclusively: an existing one is an
        error); default a random hidden name.
    """

    def __init__(self, target, flag: str = "--out", owned: dict | None = None,
                 overwrite: bool = False, name: str | None = None) -> None:
        self.target = Path(target)
        self.flag = flag
        self.owned = dict(owned or {})
        self.overwrite = overwrite
        self.anchor = nearest_existing(self.target, flag)
        base = Path(os.path.abspath(self.target)).name or "out"
        if self.target.is_dir():
            # the results are moved into it at the end: it must take new entries (tested
            # by making one, since permission bits do not tell, e.g. for root)
            try:
                fd, probe = tempfile.mkstemp(prefix=f".{STAGE_TAG}-probe-", dir=self.target)
                os.close(fd)
                os.unlink(probe)
            except OSError as exc:
                raise InputError(f"{flag} = '{_show(self.target)}': cannot write in it "
                                 f"({_reason(exc)})") from None
        try:
            if name is None:
                try:
                    self.path = Path(tempfile.mkdtemp(prefix=f".{base}.{STAGE_TAG}-",
                                                      dir=self.anchor))
                except OSError:
                    if not self.target.is_dir():
                        raise
                    # a writable folder in a read-only parent (``--out .``): stage inside
                    # it; commit moves the entries out of the stage
                    self.anchor = self.target
                    self.path = Path(tempfile.mkdtemp(prefix=f".{STAGE_TAG}-",
                                                      dir=self.target))
            else:
                self.path = self.anchor / name
                self.path.mkdir()
        except FileExistsError:
            raise InputError(f"{flag} = '{_show(self.target)}': '{_show(self.anchor / name)}' "
                             "exists (another run is writing there, or one was killed)"
                             ) from None
        except OSError as exc:
            raise InputError(f"{flag} = '{_show(self.target)}': cannot write in "
                             f"'{_show(self.anchor)}' ({_reason(exc)})") from None
        self.committed = False

    @classmethod
    def adopt(cls, path, target, flag: str = "--out", owned: dict | None = None,
              overwrite: bool = True) -> StagedDir:
        """A StagedDir for an existing folder ``path`` beside ``target`` (an interrupted
        campaign continued by ``--resume``), to :meth:`commit` it."""
        self = cls.__new__(cls)
        self.target, self.flag, self.owned = Path(target), flag, dict(owned or {})
        self.overwrite, self.path, self.committed = overwrite, Path(path), False
        self.anchor = self.path.parent
        return self

    def __enter__(self) -> StagedDir:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if not self.committed:
            self.discard()
        return False

    def discard(self) -> None:
        """Remove the temporary folder and everything in it."""
        shutil.rmtree(self.path, ignore_errors=True)

    def commit(self) -> Path:
        """Move the staged outputs to the target; returns the target."""
        try:
            self.target.parent.mkdir(parents=True, exist_ok=True)
            if not self.target.exists():
                try:
                    os.rename(self.path, self.target)
                    self.committed = True
                    return self.target
                except OSError:
                    if not self.target.exists():
                        raise
                    self.target.mkdir(exist_ok=True)  # appeared meanwhile: merge into it
            produced = {p.name for p in self.path.iterdir()}
            for entry in sorted(self.path.iterdir()):
                dst = self.target / entry.name
                if dst.exists() or dst.is_symlink():
                    if not self.overwrite:
                        raise InputError(f"{self.flag} = '{_show(self.target)}': "
                                         f"'{entry.name}' appeared there during the run; "
                                         "nothing was replaced (pass --overwrite)")
                    if entry.is_dir() or dst.is_dir():
                        _remove(dst)  # a folder the command owns: replaced as a whole
                os.replace(entry, dst)
            if self.overwrite:
                for name in self.owned:
                    if name not in produced and (self.target / name).exists():
                        _remove(self.target / name)  # a stale output of an earlier run
        except OSError as exc:
            raise InputError(f"{self.flag} = '{_show(self.target)}': cannot move the "
                             f"results into place ({_reason(exc)})") from None
        self.discard()
        self.committed = True
        return self.target


class StagedFile:
    """A fresh temporary file beside ``target``, moved into place by :meth:`commit`.

    :attr:`path` is the temporary file's name (it exists, empty, after construction: the
    writability test); the suffix of the target is kept so that writers that look at it
    (Pillow, ffmpeg) see it.
    """

    def __init__(self, target, flag: str = "--out", overwrite: bool = False) -> None:
        self.target = Path(target)
        self.flag = flag
        self.overwrite = overwrite
        anchor = nearest_existing(self.target, flag)
        try:
            fd, name = tempfile.mkstemp(prefix=f".{self.target.stem}.{STAGE_TAG}-",
                                        suffix=self.target.suffix, dir=anchor)
            os.close(fd)
        except OSError as exc:
            raise InputError(f"{flag} = '{_show(self.target)}': cannot write in "
                             f"'{_show(anchor)}' ({_reason(exc)})") from None
        self.path = Path(name)
        self.committed = False

    def __enter__(self) -> StagedFile:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if not self.committed:
            self.path.unlink(missing_ok=True)
        return False

    def commit(self) -> Path:
        """Move the written file to the target (atomically); returns the target."""
        try:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self.path, 0o666 & ~umask)  # mkstemp made it 0600
            self.target.parent.mkdir(parents=True, exist_ok=True)
            if self.target.exists() and not self.overwrite:
                raise InputError(f"{self.flag} = '{_show(self.target)}': the file appeared "
                                 "during the run; not replaced (pass --overwrite)")
            os.replace(self.path, self.target)
        except OSError as exc:
            raise InputError(f"{self.flag} = '{_show(self.target)}': cannot write it "
                             f"({_reason(exc)})") from None
        self.committed = True
        return self.target

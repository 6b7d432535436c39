"""Where a command's outputs may go: the one policy every writing command of the CLI checks before it
starts any work (issue 36), and the one way a write that fails on the way is reported.

The rules, in the order they are checked:

1. Kinds: a file output is not an existing folder, and the folder it goes in exists (``folder``: an
   output folder is a folder, or can be made).
2. An input is never written: no output is one of the inputs (resolved, so through symbolic links),
   and the names a command makes up (a sequence's frames) never go into a folder it reads frames from.
3. No two outputs on one name: two inputs whose outputs would have one name are an error naming both.
4. Nothing is replaced that this run did not write, unless ``overwrite``: then the files of the names
   this run writes are replaced, and no other file is touched (an earlier run's other files stay).
5. Temporaries: the writers write beside the output and rename (``data.io.atomic_path``); a run that
   fails removes the temporaries it made (``OutputPlan.writing``).

A refusal is an ``InvalidValueError`` naming the argument (exit 2, before any work); a write that fails
once the work has begun is a ``WriteError``, an ``OSError`` naming the file and the system's reason
(exit 1).
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, Iterator, List, Mapping, Optional, Sequence, Set

from .errors import InvalidValueError

__all__ = ["Target", "OutputPlan", "WriteError", "plan", "folder", "writing_file", "os_error_text"]


@dataclass(frozen=True)
class Target:
    """One file a command will write: ``path``, and ``source``, what makes it (an input file, or an
    option such as ``--vis``), which a refusal names."""

    path: Path
    source: str = ""


class WriteError(OSError):
    """A planned output could not be written: ``filename`` and the system's reason (``strerror``)."""

    def __str__(self) -> str:
        return f"could not write {self.filename!r}: {self.strerror}"


def os_error_text(e: OSError) -> str:
    """One line for an OSError: what failed (the file, where it names one) and the system's reason,
    e.g. ``could not write 'd.png': No space left on device``."""
    if isinstance(e, WriteError):
        return str(e)
    reason = e.strerror or str(e) or type(e).__name__
    if e.filename is None:
        return reason
    what = repr(str(e.filename)) + (f" -> {str(e.filename2)!r}" if e.filename2 is not None else "")
    return f"{what}: {reason}"


def _key(p: "str | os.PathLike") -> str:
    """A path as the comparisons see it: absolute, links resolved (case kept: POSIX file systems)."""
    return os.path.normcase(str(Path(p).resolve()))


def _temporaries(folder: Path) -> Set[str]:
    """The names in ``folder`` that look like ``atomic_path``'s temporaries (``.NAME.XXXX.tmpSUFFIX``)."""
    try:
        return {n for n in os.listdir(folder) if n.startswith(".") and ".tmp" in n}
    except OSError:
        return set()


def folder(path: "str | os.PathLike", flag: str = "out", must_exist: bool = False) -> Path:
    """``path`` checked as an output folder: an existing folder, or (unless ``must_exist``) one that
    can be made (its nearest existing ancestor is a folder). Returns it as a Path."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise InvalidValueError(f"{flag}: {str(path)!r} is a file, expected a folder")
        return p
    if must_exist:
        raise InvalidValueError(f"{flag}: {str(path)!r} is not a folder")
    up = p.resolve().parent
    while not up.exists():
        up = up.parent
    if not up.is_dir():
        raise InvalidValueError(f"{flag}: {str(path)!r} cannot be made: {str(up)!r} is a file")
    return p


class OutputPlan:
    """The checked outputs of one run (made by ``plan``): ``write`` writes one of them, ``writing``
    removes the temporaries a failed run leaves."""

    def __init__(self, targets, inputs, read_folders, overwrite: bool, flag: str, make_folders: bool) -> None:
        self.flag, self.overwrite, self.make_folders = flag, overwrite, make_folders
        self._inputs: Dict[str, str] = inputs  # key -> the input as given
        self._read_folders: Dict[str, str] = read_folders  # key -> what reads it ("--left")
        self._planned: Dict[str, Target] = {}
        self._written: Set[str] = set()
        self.replaced: List[Path] = []  # the existing files overwrite lets this run replace
        self._folders: Dict[Path, Set[str]] = {}  # each output folder's temporaries before the run
        for t in targets:
            self._check(t, self._planned)
            self._planned[_key(t.path)] = t
        self._check_existing(list(self._planned.values()))

    @property
    def paths(self) -> List[Path]:
        return [t.path for t in self._planned.values()]

    def _check(self, t: Target, taken: Mapping[str, Target]) -> None:
        """Rules 1-3 for one target against the inputs and the targets already ``taken``."""
        p, flag = Path(t.path), self.flag
        if p.is_dir():
            raise InvalidValueError(f"{flag}: {str(p)!r} is a folder, expected a file name")
        parent = p.resolve().parent
        if self.make_folders:
            folder(parent, flag)
        elif not parent.is_dir():
            raise InvalidValueError(f"{flag}: the folder of {str(p)!r} does not exist")
        where = self._read_folders.get(os.path.normcase(str(parent)))
        if where is not None:
            raise InvalidValueError(
                f"{flag}: {str(p.parent)!r} is the folder {where} reads from; its outputs would mix with "
                "(or replace) the inputs: write into another folder"
            )
        k = _key(p)
        if k in self._inputs:
            raise InvalidValueError(
                f"{flag}: {str(p)!r} is an input ({self._inputs[k]!r}); writing it would replace it: pick another name"
            )
        if k in taken:
            a, b = taken[k].source or "one output", t.source or "another"
            raise InvalidValueError(f"{flag}: {a} and {b} both map to {str(p)!r}; rename one of them")
        self._folders.setdefault(parent, _temporaries(parent))

    def _check_existing(self, targets: Sequence[Target]) -> None:
        """Rule 4: files of these names that exist already are refused unless overwrite."""
        old = [t.path for t in targets if os.path.lexists(t.path)]
        if old and not self.overwrite:
            n = len(targets)
            many = "" if n == 1 else f" ({'all' if len(old) == n else len(old)} of the {n} files this run writes exist)"
            raise InvalidValueError(
                f"{self.flag}: {str(old[0])!r} exists{many}, an earlier run's?; pass --overwrite to replace "
                f"{'it' if len(old) == 1 else 'them'}, or write elsewhere"
            )
        self.replaced += old

    def claim(self, path: "str | os.PathLike", source: str = "") -> Path:
        """``path`` about to be written: one of the planned outputs, or one no plan could foresee (the
        frames of a video whose length was unknown), checked now by the same rules."""
        k = _key(path)
        if k in self._written:
            raise InvalidValueError(f"{self.flag}: {str(path)!r} was written once already in this run")
        if k not in self._planned:
            t = Target(Path(path), source)
            self._check(t, self._planned)
            self._check_existing([t])
            self._planned[k] = t
        self._written.add(k)
        return Path(path)

    def write(self, path: "str | os.PathLike", write: Callable[[Path], object]):
        """``write(path)`` for a planned ``path``; a failure is a WriteError naming it and the reason
        (``writing_file``). Returns what ``write`` returns."""
        p = self.claim(path)
        with writing_file(p):
            return write(p)

    def remove_temporaries(self) -> None:
        """Removes the temporaries beside the outputs that this run made (never another's: those
        there before the plan stay)."""
        names = {(t.path.resolve().parent, t.path.name) for t in self._planned.values()}
        for parent, before in self._folders.items():
            for n in _temporaries(parent) - before:
                if any(n.startswith(f".{name}.") for par, name in names if par == parent):
                    try:
                        os.unlink(parent / n)
                    except OSError:
                        pass

    @contextmanager
    def writing(self) -> Iterator["OutputPlan"]:
        """The writing phase: on any failure (Ctrl-C too) the temporaries this run made are removed."""
        try:
            yield self
        except BaseException:
            self.remove_temporaries()
            raise


def plan(
    targets: Sequence[Target],
    inputs: Sequence["str | os.PathLike"] = (),
    read_folders: Optional[Mapping["str | os.PathLike", str]] = None,
    overwrite: bool = False,
    flag: str = "out",
    make_folders: bool = False,
) -> OutputPlan:
    """The outputs ``targets`` checked by the rules of the module doc before any work: ``inputs``,
    every file the run reads; ``read_folders``, the folders it reads made-up names from (folder ->
    the option that reads it, for the message); ``flag``, the argument a refusal names;
    ``make_folders``: an output's folder may be missing where it can be made (the writers make it).
    Returns the plan to write them with; raises InvalidValueError (nothing written) where a rule is
    broken."""
    keys = {_key(p): str(p) for p in inputs if p is not None}
    folders = {_key(f): what for f, what in (read_folders or {}).items()}
    return OutputPlan([Target(Path(t.path), t.source) for t in targets], keys, folders, overwrite, flag, make_folders)


@contextmanager
def writing_file(path: "str | os.PathLike") -> Iterator[None]:
    """Writes of ``path`` inside: an OSError becomes a WriteError naming ``path`` (not a temporary)
    and the system's reason. (Every writer raises one: PNGs go through ``data.io.write_png``.)"""
    try:
        yield
    except WriteError:
        raise
    except OSError as e:
        raise WriteError(e.errno, e.strerror or str(e), str(path)) from e

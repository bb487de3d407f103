"""Learning draws shared by the island processes of one host, through a private folder.

Every island of a job learns on the same draws (they are seeded by the job, not the
island), and making one (generating the floors, gridding them, building the wall
index) is about a quarter of a late generation's work. The island processes that a
launcher starts on one host (`islandgp evolve --islands N`, a worker's slots) share a
folder: the first island to reach a draw makes it and stores it there, the others wait
for it and load it. The values are the same either way, so results are too.

The folder holds pickles, so it must be private: it belongs to this user and no one
else may write to it (`tempfile.mkdtemp` makes one so). Only the latest draws are kept.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import pickle
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

from islandgp.common.errors import SettingsError

T = TypeVar("T")

ENV = "ISLANDGP_SHARED_DRAWS"  # the folder, as the launcher hands it to its islands
KEEP = 4  # draws older than the newest stored by more than this are deleted
SUFFIXES = (".pickle", ".lock", ".part")


def check_folder(folder: str | Path) -> Path:
    """The folder, if it is a directory of this user that no one else can write to
    (SettingsError naming the fault otherwise)."""
    path = Path(folder)
    try:
        st = path.stat()
    except OSError as exc:
        raise SettingsError(f"shared draws folder {path}: {exc.strerror}") from None
    if not stat.S_ISDIR(st.st_mode):
        raise SettingsError(f"shared draws folder {path}: not a directory")
    if st.st_uid != os.getuid():
        raise SettingsError(f"shared draws folder {path}: owned by another user")
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise SettingsError(f"shared draws folder {path}: others may write to it")
    return path


def new_folder() -> Path:
    """A fresh private folder for one launcher's islands (the launcher removes it)."""
    return Path(tempfile.mkdtemp(prefix="islandgp-draws-"))


class SharedDraws:
    """A `DrawShare` (islandgp.common.gp.evolution) over a private folder."""

    def __init__(self, folder: str | Path):
        self.folder = check_folder(folder)
        self.built = 0  # draws this process made
        self.loaded = 0  # draws it took from the folder

    def get_or_build(self, index: int, key: str, build: Callable[[], T]) -> T:
        """The draw from the folder, or made here and stored for the others. The folder
        only saves work: where it cannot be used (a full disk, say), the draw is made
        here all the same."""
        stem = f"{index:08d}-{key}"
        path = self.folder / f"{stem}.pickle"
        with self._locked(self.folder / f"{stem}.lock"):
            value = self._load(path)
            if value is not None:
                self.loaded += 1
                return value
            value = build()
            self.built += 1
            self._store(path, value)
        self._prune(index)
        return value

    @staticmethod
    @contextlib.contextmanager
    def _locked(path: Path) -> Iterator[None]:
        fh = None
        with contextlib.suppress(OSError):
            fh = open(path, "a")  # noqa: SIM115 (closed below)
        if fh is None:  # unlocked: at worst two islands make the same draw
            yield
            return
        with fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    @staticmethod
    def _store(path: Path, value: object) -> None:
        part = path.with_suffix(f".{os.getpid()}.part")
        try:
            with open(part, "wb") as fh:
                pickle.dump(value, fh, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(part, path)  # whole or absent, for whoever looks next
        except OSError:
            with contextlib.suppress(OSError):
                part.unlink()

    @staticmethod
    def _load(path: Path):
        """The stored value, or None where there is none (or it cannot be read: then
        this process makes the draw itself)."""
        try:
            with open(path, "rb") as fh:
                return pickle.load(fh)  # noqa: S301 (a private folder, see check_folder)
        except Exception:  # noqa: BLE001 (none yet, or damaged: many kinds of error)
            return None

    def _prune(self, newest: int) -> None:
        try:
            entries = list(self.folder.iterdir())
        except OSError:
            return
        for entry in entries:
            head = entry.name.split("-", 1)[0]
            if entry.suffix in SUFFIXES and head.isdigit() and int(head) < newest - KEEP:
                with contextlib.suppress(FileNotFoundError):
                    entry.unlink()

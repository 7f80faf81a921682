"""Where the fake sysfs tree may live: on a memory-backed file system, as the real one is.

The firmware rewrites the PWM files up to thousands of times a second and the sim
replaces the ADC files every tick. On a disk file system (ext4 here) each truncate and
each rename over a file queues real I/O (ext4's ``auto_da_alloc``): measured, the sim
then stalled for up to 1.5 s and saw about 1 in 40 of the firmware's pulse changes; on tmpfs
none of that. So when ``--dir`` is on a disk, the tree goes to ``/dev/shm`` and
``DIR/sysfs`` is a symlink to it.
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path

from sim_hal.serve.errors import SimServeError
from sim_hal.serve.sysfs_tree import TREE_PARTS

MEMORY_FS = {"tmpfs", "ramfs"}


def fs_type(path: Path) -> str:
    """The type of the file system ``path`` is on (longest mount point in /proc/mounts)."""
    target = os.path.realpath(path)
    best, kind = "", ""
    try:
        lines = Path("/proc/mounts").read_text().splitlines()
    except OSError:
        return ""
    for line in lines:
        parts = line.split()
        if len(parts) < 3:
            continue
        mnt = parts[1].replace("\\040", " ")
        if (target == mnt or target.startswith(mnt.rstrip("/") + "/")) and len(mnt) >= len(best):
            best, kind = mnt, parts[2]
    return kind


def memory_backed(path: Path) -> bool:
    return fs_type(path) in MEMORY_FS


def tree_home(directory: Path) -> Path:
    """Where to put the tree of a sim serving ``directory``."""
    if memory_backed(directory):
        return directory / "sysfs"
    shm = Path("/dev/shm")
    if shm.is_dir() and os.access(shm, os.W_OK) and memory_backed(shm):
        return shm / f"caudal-sim-{os.getpid()}" / "sysfs"
    return directory / "sysfs"  # no tmpfs at all: it works, slower


def remove_tree(root: Path) -> None:
    """Remove what a tree put in ``root`` (its ``class`` and ``bus`` parts), nothing else."""
    for part in TREE_PARTS:
        shutil.rmtree(root / part, ignore_errors=True)
    for tmp in root.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)


class TreePlace:
    """The directory of one sim's tree, with the ``DIR/sysfs`` link to it when it is elsewhere."""

    def __init__(self, directory: Path, sysfs_dir: Path | None) -> None:
        self.link = directory / "sysfs"
        if self.link.is_symlink():
            self.link.unlink()  # a previous sim's (the caller holds DIR's lock: it is not running)
        elif self.link.exists():
            shutil.rmtree(self.link)
        self.root = sysfs_dir or tree_home(directory)
        if self.root.exists():
            extra = set(os.listdir(self.root)) - set(TREE_PARTS)
            if extra:
                raise SimServeError(f"{self.root} holds other files ({', '.join(sorted(extra))}); give --sysfs-dir "
                                    "a new or empty directory")
            remove_tree(self.root)
        self.root.mkdir(parents=True, exist_ok=True)
        self._made = self.root.parent if sysfs_dir is None and self.root != self.link else None
        if self.root != self.link:
            self.link.symlink_to(self.root, target_is_directory=True)

    def release(self) -> None:
        remove_tree(self.root)
        for d in (self.root, self._made):  # only if empty: /dev/shm/caudal-sim-PID/sysfs, then its parent
            try:
                if d is not None:
                    d.rmdir()
            except OSError:
                pass
        if self.link.is_symlink():
            self.link.unlink()

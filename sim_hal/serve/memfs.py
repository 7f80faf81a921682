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
from pathlib import Path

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

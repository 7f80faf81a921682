"""Serial lines for the simulator: in-memory pipe pairs and real pty pairs.

:class:`MemorySerial` is a pyserial ``SerialBase``: the firmware uses it exactly
as a ``serial.Serial``. A pair is two ends of one null-modem cable; bytes are
delivered at once, so lockstep runs are deterministic (a kernel pty delivers
through a workqueue, at a time the simulation does not own). :class:`PtyPair`
is the real thing, for tests across processes and for ``caudal sim``.
"""
from __future__ import annotations

import os
import termios
import tty
from collections import deque
from collections.abc import Callable

import serial
from serial.serialutil import PortNotOpenError, SerialBase


class MemorySerial(SerialBase):
    """One end of an in-memory cable; ``peer`` is the other end.

    Fault hooks (``sim_hal.faults``): ``tap(data) -> data`` is what the cable
    does to the bytes this end sends (drop, corrupt, insert); ``monitor``, when
    set (a recorder: ``tools.runlog.taps.CableTap``), gets every chunk this end
    is delivered, as it arrives; :meth:`unplug`
    pulls the cable out and :meth:`replug` puts it back, after which this end
    works again only once it is reopened (``close()`` then ``open()``), as a
    tty whose USB adapter was pulled out and plugged in again.
    """

    def __init__(self, name: str, baudrate: int = 9600) -> None:
        self._rx: deque[bytes] = deque()
        self._rx_len = 0
        self._rx_head = b""
        self.peer: MemorySerial | None = None
        self.unplugged = False
        self.tap: Callable[[bytes], bytes] | None = None
        self.monitor: bytearray | None = None
        self._stale = False  # unplugged since this handle was opened: dead until reopened
        self.reopens = 0
        self.bytes_written = 0
        self.bytes_dropped = 0
        super().__init__(port=None, baudrate=baudrate, timeout=0)
        self.name = name
        self.is_open = True

    # SerialBase hooks
    def open(self) -> None:
        if self.unplugged:
            raise serial.SerialException(f"could not open port {self.name}: [Errno 2] No such file or directory")
        if self._stale:
            self._stale = False
            self.reopens += 1
            self.reset_input_buffer()
        self.is_open = True

    def close(self) -> None:
        self.is_open = False

    def _reconfigure_port(self, force_update: bool = False) -> None:
        pass

    def unplug(self) -> None:
        """Pull this end's cable out: reads and writes fail until replugged and reopened."""
        self.unplugged = True
        self._stale = True
        self.reset_input_buffer()

    def replug(self) -> None:
        """Plug the cable back in; this handle stays dead until ``close()`` + ``open()``."""
        self.unplugged = False

    @property
    def in_waiting(self) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        if self._stale:
            raise serial.SerialException(f"{self.name}: device disconnected (reopen the port once it is back)")
        return self._rx_len

    def deliver(self, data: bytes) -> None:
        self._rx.append(data)
        self._rx_len += len(data)
        if self.monitor is not None:
            self.monitor += data

    def read(self, size: int = 1) -> bytes:
        if not self.is_open:
            raise PortNotOpenError()
        if self.unplugged or self._stale:
            raise serial.SerialException(f"{self.name}: device disconnected")
        rx = self._rx
        if not rx or size <= 0:
            return b""
        if len(rx) == 1 and len(rx[0]) <= size and type(rx[0]) is bytes:  # one whole chunk (the usual case)
            chunk = rx.popleft()
            self._rx_len -= len(chunk)
            return chunk
        out = bytearray()
        while len(out) < size and self._rx:
            chunk = self._rx.popleft()
            need = size - len(out)
            if len(chunk) > need:
                self._rx.appendleft(chunk[need:])
                chunk = chunk[:need]
            out += chunk
        self._rx_len -= len(out)
        return bytes(out)

    def read_all(self) -> bytes:
        return self.read(self._rx_len)

    def write(self, data: bytes | bytearray | memoryview) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        if self.unplugged or self._stale:
            raise serial.SerialException(f"{self.name}: device disconnected")
        b = bytes(data)
        self.bytes_written += len(b)
        if self.peer is not None and self.peer.is_open and not self.peer.unplugged:
            out = b if self.tap is None else self.tap(b)
            if out:
                self.peer.deliver(out)
        else:
            self.bytes_dropped += len(b)
        return len(b)

    def flush(self) -> None:
        pass

    def reset_input_buffer(self) -> None:
        self._rx.clear()
        self._rx_len = 0

    def reset_output_buffer(self) -> None:
        pass


def memory_pair(name: str, baudrate: int = 9600) -> tuple[MemorySerial, MemorySerial]:
    """(device end, host end) of one cable."""
    a = MemorySerial(f"{name}-device", baudrate)
    b = MemorySerial(f"{name}-host", baudrate)
    a.peer, b.peer = b, a
    return a, b


class PtyPair:
    """A real pseudo-terminal: the device writes ``master_fd``; hosts open ``slave_path``.

    The master is raw and non-blocking. ``link`` makes a stable symlink to the
    slave (``/tmp/caudal/imu_peduncle``) so a configuration can name it.
    Fault hooks: :meth:`unplug` makes the pty and its link go away (a host
    reading it gets EIO, opening the link fails; what the device writes is
    lost), :meth:`replug` makes a new one at the same link, as a USB adapter
    pulled out and plugged back in.
    """

    def __init__(self, link: str | None = None) -> None:
        self.link = link
        self.unplugged = False
        self.bytes_lost = 0
        self._open_pty()

    def _open_pty(self) -> None:
        link = self.link
        self.master_fd, self.slave_fd = os.openpty()
        tty.setraw(self.master_fd)
        tty.setraw(self.slave_fd)
        attrs = termios.tcgetattr(self.slave_fd)
        attrs[3] &= ~termios.ECHO
        termios.tcsetattr(self.slave_fd, termios.TCSANOW, attrs)
        os.set_blocking(self.master_fd, False)
        self.slave_path = os.ttyname(self.slave_fd)
        if link is not None:
            os.makedirs(os.path.dirname(link) or ".", exist_ok=True)
            try:
                os.unlink(link)
            except FileNotFoundError:
                pass
            os.symlink(self.slave_path, link)

    @property
    def path(self) -> str:
        return self.link or self.slave_path

    def unplug(self) -> None:
        """The pty and its link go away; the device's writes are lost until :meth:`replug`."""
        if self.unplugged:
            return
        self.unplugged = True
        self._close_fds()
        self._unlink()

    def replug(self) -> None:
        """A new pty at the same link (a host must reopen the link to use it)."""
        if self.unplugged:
            self._open_pty()
            self.unplugged = False

    def _close_fds(self) -> None:
        for fd in (self.master_fd, self.slave_fd):
            try:
                os.close(fd)
            except OSError:
                pass
        self.master_fd = self.slave_fd = -1

    def _unlink(self) -> None:
        if self.link is not None:
            try:
                if os.path.islink(self.link):
                    os.unlink(self.link)
            except OSError:
                pass

    def write(self, data: bytes) -> int:
        """Write what the pty takes now (non-blocking); returns the count written."""
        if self.unplugged:
            self.bytes_lost += len(data)
            return len(data)  # gone, as into a cable that leads nowhere
        try:
            return os.write(self.master_fd, data)
        except BlockingIOError:
            return 0

    def read(self, size: int = 4096) -> bytes:
        if self.unplugged:
            return b""
        try:
            return os.read(self.master_fd, size)
        except (BlockingIOError, OSError):
            return b""

    def close(self) -> None:
        if not self.unplugged:  # unplugged: the descriptors are closed already (their numbers may be reused)
            self._close_fds()
            self.unplugged = True
        self._unlink()

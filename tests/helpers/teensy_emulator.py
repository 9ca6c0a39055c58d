"""A Teensy running ``teensy_trigger.ino``, emulated on the master side of a real pseudo-terminal.

``with TeensyEmulator() as teensy:`` opens a pty pair (``os.openpty``); the host
code opens ``teensy.port`` (the slave, ``/dev/pts/N``) with pyserial exactly as
it would open ``/dev/ttyACM0``, and a thread answers the protocol of
``runtime/daq/trigger.py``.  Options make it misbehave: ``silent`` (never
answers), ``no_ack`` (answers PING/WIDTH but never acknowledges a FIRE),
``identity`` (what PONG says); :meth:`unplug` makes it vanish mid-run.  ``fires``
lists (seq, micros, width) of each
pulse, as a logic analyser on the TTL line would.
"""

from __future__ import annotations

import os
import select
import termios
import threading
import time
import tty


class TeensyEmulator:
    def __init__(self, *, silent: bool = False, no_ack: bool = False,
                 identity: str = "cps-teensy-trigger 1", ack_delay: float = 0.0002):
        self.silent = silent
        self.no_ack = no_ack
        self.identity = identity
        self.ack_delay = ack_delay
        self.width_us = 1000
        self.fires: list[tuple[int, int, int]] = []
        self.lines: list[str] = []
        self._t0 = time.perf_counter()
        self._stop = threading.Event()
        self.unplugged = threading.Event()
        self.unplugged_at = None

    def micros(self) -> int:
        return int((time.perf_counter() - self._t0) * 1e6) & 0xFFFFFFFF

    def __enter__(self) -> "TeensyEmulator":
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave, termios.TCSANOW)
        self.port = os.ttyname(self.slave)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._stop.is_set():            # unplugged: wait for the port to be gone
            self.unplugged.wait(timeout=2.0)
        else:
            self._stop.set()
            self._close()

    def unplug(self) -> None:
        """The Teensy disappears (USB cable pulled): the pty's master side closes, so the
        host's port reports an I/O error and /dev/pts/N goes away.  Returns at once (it
        may be called inside a control step); ``unplugged`` is set when the port is gone."""
        self._stop.set()
        threading.Thread(target=self._close, daemon=True).start()

    def _close(self) -> None:
        self._thread.join(timeout=1.0)    # then no thread touches the descriptors
        for fd in (self.master, self.slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = -1
        self.unplugged_at = time.perf_counter()
        self.unplugged.set()

    def _send(self, text: str) -> None:
        os.write(self.master, (text + "\n").encode("ascii"))

    def _run(self) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.master], [], [], 0.02)
            except (OSError, ValueError):     # unplugged
                return
            if not ready:
                continue
            try:
                chunk = os.read(self.master, 256)
            except OSError:
                return
            buf += chunk.replace(b"\r", b"")
            while b"\n" in buf:
                raw, buf = buf.split(b"\n", 1)
                line = raw.decode("ascii", "replace").strip()
                if line:
                    self.lines.append(line)
                    try:
                        self._handle(line)
                    except OSError:           # unplugged while answering
                        return

    def _handle(self, line: str) -> None:
        if self.silent:
            return
        parts = line.split()
        if parts[0] == "PING":
            self._send(f"PONG {self.micros()} {self.identity}")
        elif parts[0] == "WIDTH" and len(parts) == 2 and parts[1].isdigit():
            self.width_us = int(parts[1])
            self._send(f"OK WIDTH {self.width_us}")
        elif parts[0] == "FIRE" and len(parts) == 2 and parts[1].isdigit():
            t = self.micros()
            self.fires.append((int(parts[1]), t, self.width_us))
            if not self.no_ack:
                time.sleep(self.ack_delay)
                self._send(f"ACK {parts[1]} {t}")
        else:
            self._send(f"ERR unknown command {line!r}")

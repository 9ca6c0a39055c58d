"""The PIV trigger: a Teensy on USB serial that turns a start command into one TTL pulse.

Protocol (ASCII lines ending in ``\\n``; the sketch is
``runtime/firmware/teensy_trigger/teensy_trigger.ino``):

====================  ==========================================  ==========================
host sends            Teensy answers                              meaning
====================  ==========================================  ==========================
``PING``              ``PONG <micros> cps-teensy-trigger 1``      identify; protocol version 1
``WIDTH <us>``        ``OK WIDTH <us>``                           pulse width (default 1000)
``FIRE <seq>``        ``ACK <seq> <micros>``                      one pulse; micros() at its
                                                                  rising edge
anything else         ``ERR <text>``
====================  ==========================================  ==========================

The host opens the port (a clear :class:`TriggerError` if it is missing),
checks ``PONG`` within the timeout, sets the width, and fires without
waiting: :meth:`SerialTrigger.fire` writes ``FIRE`` and returns the host time
at once (a real-time step cannot wait for a USB round trip); a reader thread
collects the ``ACK`` and :meth:`SerialTrigger.acknowledged` reports it.  A port
that vanishes (the Teensy unplugged, its USB reset) ends the reader thread with
an error that :meth:`SerialTrigger.fault` reports; the daq loop asks it every
step of a PIV trial.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Optional

from .hardware import TriggerError

PROTOCOL = "cps-teensy-trigger"
VERSION = "1"
BAUD = 115200          # nominal: USB CDC ignores it


class SerialTrigger:
    def __init__(self, port: str, *, pulse: float = 0.001, timeout: float = 1.0):
        self.port = port
        self.timeout = float(timeout)
        self._acks: dict[int, float] = {}
        self._fired: dict[int, float] = {}
        self._seq = 0
        self._errors: list[str] = []
        self._closed = threading.Event()
        if not os.path.exists(port):
            raise TriggerError(f"PIV trigger: serial port {port} not found -- is the Teensy "
                               f"plugged in? (set wiring.trigger_port in the rig file or "
                               f"piv.trigger.port in the recipe)")
        try:
            import serial
        except ImportError:
            raise TriggerError("PIV trigger: pyserial is not installed (pip install pyserial)") from None
        try:
            self.serial = serial.Serial(port, BAUD, timeout=0.05, write_timeout=self.timeout)
        except (OSError, serial.SerialException) as exc:
            raise TriggerError(f"PIV trigger: cannot open {port}: {exc}") from None
        try:
            self.serial.reset_input_buffer()
            self._send("PING")
            line = self._readline(self.timeout)
            if not line.startswith("PONG ") or PROTOCOL not in line:
                raise TriggerError(f"PIV trigger: no {PROTOCOL} on {port} (answer to PING: "
                                   f"{line!r} within {self.timeout:g} s) -- is teensy_trigger.ino "
                                   f"flashed?")
            width = max(int(round(pulse * 1e6)), 1)
            self._send(f"WIDTH {width}")
            line = self._readline(self.timeout)
            if line != f"OK WIDTH {width}":
                raise TriggerError(f"PIV trigger: {port} answered {line!r} to WIDTH {width}")
        except TriggerError:
            self.serial.close()
            raise
        self._reader = threading.Thread(target=self._read_loop, name="cps-piv-trigger", daemon=True)
        self._reader.start()

    # --- the wire --------------------------------------------------------------------------
    def _send(self, text: str) -> None:
        import serial

        try:
            self.serial.write((text + "\n").encode("ascii"))
        except (OSError, serial.SerialException) as exc:
            raise TriggerError(f"PIV trigger: write to {self.port} failed: {exc}") from None

    def _readline(self, timeout: float) -> str:
        """One line within ``timeout`` (before the reader thread runs)."""
        end = time.monotonic() + timeout
        buf = b""
        while time.monotonic() < end:
            try:
                chunk = self.serial.readline()
            except OSError as exc:
                raise TriggerError(f"PIV trigger: read from {self.port} failed: {exc}") from None
            buf += chunk
            if buf.endswith(b"\n"):
                return buf.decode("ascii", "replace").strip()
        return buf.decode("ascii", "replace").strip()

    def _read_loop(self) -> None:
        buf = b""
        while not self._closed.is_set():
            try:
                chunk = self.serial.read(64)
            except Exception as exc:  # noqa: BLE001 - a vanished port: the loop sees fault()
                if not self._closed.is_set():
                    self._errors.append(f"serial port {self.port} vanished (read failed: {exc})")
                return
            if not chunk:
                continue
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                parts = line.decode("ascii", "replace").split()
                if len(parts) == 3 and parts[0] == "ACK":
                    try:
                        self._acks[int(parts[1])] = int(parts[2]) / 1e6
                    except ValueError:
                        self._errors.append(f"bad acknowledgement {line!r}")
                elif parts and parts[0] == "ERR":
                    self._errors.append(" ".join(parts[1:]))

    # --- PivTrigger --------------------------------------------------------------------------
    def fire(self) -> float:
        if self._errors:
            raise TriggerError(f"PIV trigger: {self._errors[-1]}")
        self._seq += 1
        t = time.perf_counter()
        self._send(f"FIRE {self._seq}")
        self._fired[self._seq] = t
        return t

    def fault(self) -> Optional[str]:
        """Why the trigger can no longer be used (the port vanished, the Teensy reported an
        error), or None; cheap enough to ask every control step."""
        if self._errors:
            return self._errors[-1]
        if not self._reader.is_alive() and not self._closed.is_set():
            return f"the reader of {self.port} stopped"
        return None

    def acknowledged(self) -> Optional[tuple[float, float]]:
        if self._errors:
            raise TriggerError(f"PIV trigger: {self._errors[-1]}")
        t = self._acks.get(self._seq)
        return None if t is None else (self._fired[self._seq], t)

    def close(self) -> None:
        self._closed.set()
        try:
            self._reader.join(timeout=0.5)
        except AttributeError:
            pass
        try:
            self.serial.close()
        except Exception:  # noqa: BLE001
            pass

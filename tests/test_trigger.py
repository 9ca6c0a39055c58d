"""The PIV trigger over pyserial, against a Teensy emulated on a real pseudo-terminal pair."""

from __future__ import annotations

import threading
import time

import pytest

from cpsrecipe.runtime.daq.hardware import TriggerError
from cpsrecipe.runtime.daq.trigger import SerialTrigger
from helpers.teensy_emulator import TeensyEmulator


def wait_ack(trigger, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ack = trigger.acknowledged()
        if ack is not None:
            return ack
        time.sleep(0.001)
    return None


class HeldTeensy(TeensyEmulator):
    """A Teensy whose acknowledgement of a FIRE waits until the test releases it."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.release = threading.Event()

    def _handle(self, line: str) -> None:
        if line.startswith("FIRE"):
            self.release.wait(10)
        super()._handle(line)


def test_handshake_width_fire_and_acknowledge():
    with HeldTeensy() as teensy:
        trig = SerialTrigger(teensy.port, pulse=0.001, timeout=0.5)
        try:
            assert teensy.lines[:2] == ["PING", "WIDTH 1000"]
            t0 = time.perf_counter()
            host = trig.fire()
            assert t0 <= host <= time.perf_counter()
            # fire does not wait for the round trip: it returned while the answer is held
            assert trig.acknowledged() is None and not teensy.fires
            teensy.release.set()
            ack = wait_ack(trig)
            assert ack is not None
            assert ack[0] == host
            assert teensy.fires == [(1, int(round(ack[1] * 1e6)), 1000)]
            host2 = trig.fire()                      # each fire has its own sequence number
            ack2 = wait_ack(trig)
            assert ack2[0] == host2 and teensy.fires[-1][0] == 2 and ack2[1] >= ack[1]
        finally:
            trig.close()


def test_pulse_width_from_the_recipe():
    with TeensyEmulator() as teensy:
        trig = SerialTrigger(teensy.port, pulse=0.0025, timeout=0.5)
        trig.fire()
        assert wait_ack(trig) is not None
        trig.close()
        assert teensy.fires[0][2] == 2500


def test_missing_port_is_a_clear_error():
    with pytest.raises(TriggerError) as err:
        SerialTrigger("/dev/ttyACM97", timeout=0.2)
    text = str(err.value)
    assert "/dev/ttyACM97 not found" in text and "Teensy" in text and "trigger_port" in text


def test_silent_device_times_out_with_a_clear_error():
    with TeensyEmulator(silent=True) as teensy:
        t0 = time.monotonic()
        with pytest.raises(TriggerError) as err:
            SerialTrigger(teensy.port, timeout=0.2)
        assert time.monotonic() - t0 >= 0.2                 # it waited its timeout, no less
        assert "PING" in str(err.value) and "teensy_trigger.ino" in str(err.value)


def test_wrong_device_is_refused():
    with TeensyEmulator(identity="some-other-gadget 3") as teensy:
        with pytest.raises(TriggerError, match="no cps-teensy-trigger"):
            SerialTrigger(teensy.port, timeout=0.3)


def test_no_acknowledgement_is_reported_as_none():
    with TeensyEmulator(no_ack=True) as teensy:
        trig = SerialTrigger(teensy.port, timeout=0.3)
        trig.fire()
        assert wait_ack(trig, 0.3) is None
        assert len(teensy.fires) == 1          # the pulse left; only the answer is missing
        trig.close()

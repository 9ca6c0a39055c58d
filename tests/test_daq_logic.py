"""The pure logic under the daq backend: ATI calibration files, the wiring check, counter
coercion and the command map, encoder scale, brake logic, the timing summary."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cpsrecipe.errors import InputError, InputErrors
from cpsrecipe.loading import load_rig
from cpsrecipe.runtime.calibration import parse_ati_cal
from cpsrecipe.runtime.daq import status as S
from cpsrecipe.runtime.daq.hardware import (BrakeLogic, EncoderScale, coerce_counter_hz,
                                            command_resolution, freqout_frequencies, frequency_of,
                                            position_of)
from cpsrecipe.runtime.daq.wiring import check_wiring, require_wiring
from cpsrecipe.runtime.kernel import linear_map
from cpsrecipe.runtime.realtime import StepTiming, format_summary

ROOT = Path(__file__).resolve().parents[1]
CAL = ROOT / "tests" / "data" / "ati-mini40-FT99999.cal"
RIG = load_rig(ROOT / "recipes" / "rigs" / "isu-4axis.yaml")[0]


def rewired(**update):
    return RIG.model_copy(update={"wiring": RIG.wiring.model_copy(update=update)})


# --- ATI calibration ------------------------------------------------------------------------
def user_rows() -> np.ndarray:
    rows = [line.split('values="')[1].split('"')[0].split() for line in CAL.read_text().splitlines()
            if "<UserAxis" in line]
    return np.array(rows, dtype=float)


def test_ati_cal_user_axis_rows():
    m = parse_ati_cal(CAL)
    np.testing.assert_allclose(m, user_rows())          # N and N-m: SI already
    assert m.shape == (6, 6) and abs(np.linalg.det(m)) > 1e-9


def test_ati_cal_axis_rows_scale_and_basic_transform(tmp_path):
    """Without UserAxis rows: Axis values / scale, moved by BasicTransform (M' = M - d x F)."""
    text = "\n".join(line for line in CAL.read_text().splitlines() if "<UserAxis" not in line)
    (tmp_path / "a.cal").write_text(text)
    np.testing.assert_allclose(parse_ati_cal(tmp_path / "a.cal"), user_rows(), atol=1e-5)
    no_tr = text.replace('Dz="0.0105"', 'Dz="0"')
    (tmp_path / "b.cal").write_text(no_tr)
    m = parse_ati_cal(tmp_path / "b.cal")
    np.testing.assert_allclose(m[:3], user_rows()[:3], atol=1e-5)   # forces unchanged
    assert not np.allclose(m[3:5], user_rows()[3:5], atol=1e-5)    # Tx, Ty moved by Dz
    (tmp_path / "c.cal").write_text(text.replace('Rz="0"', 'Rz="90"'))
    with pytest.raises(InputError, match="rotations are not supported"):
        parse_ati_cal(tmp_path / "c.cal")


def test_ati_cal_units_converted_to_si(tmp_path):
    text = CAL.read_text().replace('ForceUnits="N"', 'ForceUnits="lbf"') \
                          .replace('TorqueUnits="N-m"', 'TorqueUnits="lbf-in"')
    (tmp_path / "lbf.cal").write_text(text)
    m = parse_ati_cal(tmp_path / "lbf.cal")
    np.testing.assert_allclose(m[:3], user_rows()[:3] * 4.4482216152605)
    np.testing.assert_allclose(m[3:], user_rows()[3:] * 0.1129848290276167)


@pytest.mark.parametrize("edit,message", [
    (lambda t: t.replace('<UserAxis Name="Tz"', '<UserAxis Name="Qz"'), r"lacks UserAxis rows \['Tz'\]"),
    (lambda t: t.replace('TorqueUnits="N-m"', 'TorqueUnits="furlong"'), "unsupported units"),
    (lambda t: t.replace("0.00462", "abc"), "non-numeric"),
    (lambda t: t.replace("</FTSensor>", ""), "cannot read"),
])
def test_ati_cal_errors(tmp_path, edit, message):
    (tmp_path / "bad.cal").write_text(edit(CAL.read_text()))
    with pytest.raises(InputError, match=message):
        parse_ati_cal(tmp_path / "bad.cal")


def test_ati_cal_tares_like_the_kernel():
    """FT = U (V - V_bias) with the file's matrix, through the kernel's step."""
    from cpsrecipe.runtime.kernel import volts_to_load

    m = parse_ati_cal(CAL)
    bias = np.array([0.1, -0.2, 0.05, 0.0, 0.3, -0.1])
    load = np.array([2.0, -1.0, 10.0, 0.1, -0.05, 0.02])
    volts = np.tile(np.linalg.solve(m, load) + bias, (4, 1))
    out = np.zeros(6)
    volts_to_load(volts, bias, m, out)
    np.testing.assert_allclose(out, load, atol=1e-9)


# --- wiring -----------------------------------------------------------------------------------
def test_shipped_wiring_fits_one_pcie_6363():
    rep = check_wiring(RIG)
    assert not rep.errors and not rep.warnings
    assert any(n.startswith("theta: one counter step") for n in rep.notes)
    # theta's E3 on port0: 20,000 edges/s at 360 deg/s, 5 samples an edge, a multiple of 4 kHz
    assert "theta encoder on port0/line1:2: 100 kHz digital input (25 samples per AI sample), " \
           "0.018 deg a count" in rep.notes


def test_freqout_cannot_make_1_to_2_khz():
    rig = rewired(commands={"X": "ctr0", "Y": "ctr1", "Z": "freqout", "theta": "ctr2"},
                  encoders={"theta": "ctr3"})
    rep = check_wiring(rig)
    assert len(rep.errors) == 1 and "Z command on freqout" in rep.errors[0]
    assert "6.25 kHz" in rep.errors[0] and "put Z on a counter" in rep.errors[0]
    rep = check_wiring(rig, emulated=True)
    assert not rep.errors and "models it as a counter" in rep.warnings[0]


def test_more_counters_than_the_device_has_names_every_signal():
    rig = rewired(commands={"X": "ctr0", "Y": "ctr1", "Z": "ctr4", "theta": "ctr2"},
                  encoders={"theta": "ctr3"})
    with pytest.raises(InputErrors) as err:
        require_wiring(rig, emulated=True)
    text = str(err.value)
    assert "wiring needs 5 counters but a PCIe-6363 has 4 (ctr0-ctr3)" in text
    for signal in ("X command ctr0", "Y command ctr1", "Z command ctr4", "theta command ctr2",
                   "theta encoder ctr3"):
        assert signal in text


@pytest.mark.parametrize("update,message", [
    ({"commands": {"X": "ctr0", "Y": "ctr0", "Z": "ctr1", "theta": "ctr2"}, "encoders": {}},
     "ctr0 is wired to 2 signals: X command, Y command"),
    ({"commands": {"X": "ctr0", "Y": "ctr1", "Z": "ctr2", "theta": "freqout"}, "encoders": {}},
     "theta command on freqout"),
    ({"ft": ["ai0", "ai1", "ai2", "ai3", "ai4"]}, "needs 6 analog inputs"),
    ({"ft": ["ai0", "ai1", "ai2", "ai3", "ai4", "ai9"]}, "differential mode"),
    ({"ft": ["ai0", "ai1", "ai2", "ai3", "ai4", "ai40"]}, "ai0-ai31"),
    ({"brake": "port7/line0"}, "brake line port7/line0"),
    ({"product": "PCIe-9999"}, "unknown DAQ product"),
    ({"commands": {"X": "ctr0", "Y": "ctr1", "Z": "ctr2", "theta": "ao0"}, "encoders": {}},
     "a pulse train needs a counter"),
])
def test_wiring_errors(update, message):
    rep = check_wiring(rewired(**update), emulated=False)
    assert any(message in e for e in rep.errors), rep.errors


def test_four_counter_wiring_is_clean_and_warns_about_the_encoder():
    rep = check_wiring(rewired(commands={"X": "ctr0", "Y": "ctr1", "Z": "ctr2", "theta": "ctr3"},
                               encoders={}))
    assert not rep.errors
    assert any("theta has an encoder" in w for w in rep.warnings)


# --- command map, counter coercion, resolution ---------------------------------------------------
def test_command_map_matches_the_kernel_and_the_rig_model():
    for axis in ("X", "Y", "Z", "theta"):
        ax = RIG.axes[axis]
        row = np.array([*ax.command.position, *ax.command.frequency])
        for x in np.linspace(*ax.command.position, 7):
            f = frequency_of(row, x)
            assert f == pytest.approx(linear_map(x, *row))
            assert f == pytest.approx(float(ax.command.frequency_of(x)))
            assert position_of(row, f) == pytest.approx(x)
        assert frequency_of(row, ax.command.position[1] * 10) == ax.command.frequency[1]   # clamped
        assert frequency_of(row, ax.command.position[0] * 10) == ax.command.frequency[0]


def test_counter_coercion():
    assert coerce_counter_hz(1000.0) == 1000.0                  # 100000 ticks
    f = coerce_counter_hz(7500.0)                               # 13333.3 ticks: 6667 + 6667
    assert f == pytest.approx(100e6 / 13334)
    for hz in np.linspace(1000, 10000, 50):
        c = coerce_counter_hz(hz)
        assert abs(c - hz) <= hz * hz / 100e6 + 1e-9            # within one 2-tick step
        assert coerce_counter_hz(c) == c                          # idempotent
    assert coerce_counter_hz(60e6) == 25e6                       # at least 2 + 2 ticks
    with pytest.raises(ValueError):
        coerce_counter_hz(0.0)


def test_freqout_and_resolution():
    freqs = freqout_frequencies()
    assert min(freqs) == 6250.0 and max(freqs) == 20e6 and len(freqs) == 40      # 48 less the 10/20 MHz duplicates
    row = lambda a: np.array([*RIG.axes[a].command.position, *RIG.axes[a].command.frequency])  # noqa: E731
    assert command_resolution(row("X")) == pytest.approx(2 * 6000 ** 2 / 100e6 * 2.7 / 5000, rel=1e-3)
    # theta's default range (pitch): 240 deg over 5 kHz, 2 f^2 / 100 MHz at 10 kHz
    assert np.degrees(command_resolution(row("theta"))) == pytest.approx(
        2 * 10000 ** 2 / 100e6 * 240 / 5000, rel=1e-3)
    wide = RIG.axes["theta"].command_map("continuous")   # 32 rev over 1-6 kHz
    assert np.degrees(command_resolution(np.array([*wide.position, *wide.frequency]))) == \
        pytest.approx(2 * 6000 ** 2 / 100e6 * 32 * 360 / 5000, rel=1e-3)


def test_encoder_scale():
    s = EncoderScale(20000)
    s.zero_at(1234.0, 0.5)
    assert s.angle(1234.0) == pytest.approx(0.5)
    assert s.angle(1234.0 + 20000) == pytest.approx(0.5 + 2 * np.pi)
    assert s.counts(s.angle(777.0)) == pytest.approx(777.0)


def test_brake_logic():
    b = BrakeLogic()
    assert b.level(True) is False and b.level(False) is True       # energise to release
    b.engage(0.1)
    assert not b.violates(0.1) and not b.violates(0.1 + 5e-7) and b.violates(0.1 + 1e-5)
    b.release()
    assert not b.violates(0.2)
    z = np.zeros(10)
    assert not b.z_moves(np.zeros(10, dtype=np.int8), z)            # locked
    assert not b.z_moves(np.ones(10, dtype=np.int8), z)             # active, standing still
    assert b.z_moves(np.ones(10, dtype=np.int8), np.linspace(0, 0.01, 10))
    assert b.z_moves(np.full(10, 2, dtype=np.int8), z)               # passive


# --- status text and timing summary ------------------------------------------------------------
def test_describe():
    assert S.describe(10) is None and S.describe(40) is None
    detail = "reading the F/T sensor: DAQmx error -200279:\n  buffer overwritten"
    assert S.describe(S.DAQ_ERROR, detail) == ("DAQ error: reading the F/T sensor: DAQmx error "
                                               "-200279: buffer overwritten")
    assert S.describe(S.DAQ_ERROR) == "DAQ error"      # no occurrence's text kept anywhere
    assert S.describe(S.LOOP_STALL).startswith("control loop stalled")


def test_step_timing_summary():
    t = StepTiming(100, 0.001)
    for k in range(100):
        late = k in (50, 51, 52)
        t.add(k, 0.0015 if late else 0.00001, 0.00005, late)
    s = t.summary()
    assert s["steps"] == 100 and s["late_steps"] == 3 and s["max_consecutive_late"] == 3
    assert s["missed_deadlines"] == 3 and s["step_p50_s"] == pytest.approx(5e-5)
    assert s["latency_max_s"] == pytest.approx(0.00155)
    line = format_summary({**s, "sched": "SCHED_FIFO 80"}, label="trial 0001 ")
    assert line.startswith("trial 0001 timing over 100 steps at 1000 Hz: step 50/50/50 us")
    assert "3 missed deadlines" in line and "SCHED_FIFO 80" in line

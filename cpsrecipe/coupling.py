"""The payload's own static moment in a passive axis's coupling terms (issue 13).

A passive axis's ``extra`` terms are the effective structure's couplings, as its
``mass`` is the effective m of eq. 1: section 3.2's I theta'' = M_p - kappa theta +
S h'' cos(theta) has S = m_foil r, the static moment of the whole foil.  The F/T sensor
already carries the payload's own part of every such term (its centre of mass (c_x, c_y)
off the theta axis; ``rig.Payload``): on Mz, -m (c_x cos(theta) - c_y sin(theta)) y''
and m (c_x sin(theta) + c_y cos(theta)) x''; on the lab's F_y and F_x, the tangential
-m (c_x cos(theta) - c_y sin(theta)) theta'' and m (c_x sin(theta) + c_y cos(theta))
theta'' (runtime/sim/plant.py ``sensor_load`` is the rigid body the simulator flies).
So the kernel adds ``virtual_gain = gain - payload_coupling``, as it integrates
m_virtual = m - m_physical; without it the realised S was S - m c_x (the rig file's
0.8 kg, 7 mm aft: 1.96e-2 kg m for passive-pitch-validation's 1.4e-2).

A coupling the recipe does not declare is taken off too: the compiler adds it as a
term of gain 0 (``implicit_couplings``; ``source: payload`` in the trial list).  Only
acceleration terms have a payload counterpart of the kernel's form; the centripetal
m c theta'^2 on F_x/F_y is not one (docs/stability.md, section 1).
"""

from __future__ import annotations

from .rig import Rig

# (driving load, frame, signal axis, factor) -> (coefficient of m c_x, of m c_y) of the
# payload's own load on the driving load per unit of the signal's acceleration.  "lab" is
# also a sensor fixed in the lab; "sensor" is a turning sensor's own frame.  Mz does not
# turn, so it is the same in both.
_MZ = {("Y", "cos(theta)"): (-1.0, 0.0), ("Y", "sin(theta)"): (0.0, 1.0),
       ("X", "sin(theta)"): (1.0, 0.0), ("X", "cos(theta)"): (0.0, 1.0)}
PAYLOAD_TERMS = {
    ("Mz", "lab"): _MZ, ("Mz", "sensor"): _MZ,
    ("Fy", "lab"): {("theta", "cos(theta)"): (-1.0, 0.0), ("theta", "sin(theta)"): (0.0, 1.0)},
    ("Fx", "lab"): {("theta", "sin(theta)"): (1.0, 0.0), ("theta", "cos(theta)"): (0.0, 1.0)},
    ("Fy", "sensor"): {("theta", "1"): (-1.0, 0.0)},
    ("Fx", "sensor"): {("theta", "1"): (0.0, 1.0)},
}


def payload_coupling(rig: Rig, load: str, frame: str, signal_axis: str, signal: str,
                     factor: str) -> float:
    """The gain of the payload's own load in the form of an extra term (``signal`` of
    ``signal_axis`` times ``factor``) on a passive axis driven by ``load`` in ``frame``:
    what the sensor already carries of it (0 when the payload has no such term)."""
    payload = getattr(rig, "payload", None)
    if payload is None or signal != "acceleration":
        return 0.0
    turning = frame == "sensor" and rig.sensor_mount.turns
    table = PAYLOAD_TERMS.get((load, "sensor" if turning else "lab"), {})
    kx, ky = table.get((signal_axis, factor), (0.0, 0.0))
    cx, cy, _ = payload.centre_of_mass
    return float(payload.mass) * (kx * float(cx) + ky * float(cy))


#: the kernel's extra terms per passive axis (runtime/kernel.py MAX_EXTRA)
KERNEL_TERMS = 4


def implicit_couplings(rig: Rig, load: str, frame: str, declared, moving) -> list[tuple]:
    """The payload's own couplings a passive axis driven by ``load`` in ``frame`` has that
    the recipe does not declare (``declared``: (signal axis, signal, factor) of its
    terms), on the axes that move in the trial (``moving``): (signal axis, factor, the
    payload's gain) each.  The compiler adds each as an extra term of gain 0, so the
    kernel takes the payload's own term off as for a declared one: the effective
    structure the recipe describes has none."""
    turning = frame == "sensor" and rig.sensor_mount.turns
    table = PAYLOAD_TERMS.get((load, "sensor" if turning else "lab"), {})
    out = []
    for src, factor in table:
        if src not in moving or (src, "acceleration", factor) in set(declared):
            continue
        own = payload_coupling(rig, load, frame, src, "acceleration", factor)
        if own != 0.0:
            out.append((src, factor, own))
    return out


def virtual_gain(term, passive, rig: Rig) -> float:
    """The gain the kernel adds for ``term`` of ``passive``: recorded by the compiler,
    or, in a trial list written before it was, the term's gain less the payload's own."""
    if getattr(term, "virtual_gain", None) is not None:
        return float(term.virtual_gain)
    return float(term.gain) - payload_coupling(rig, passive.load, passive.frame, term.signal_axis,
                                               term.signal, term.factor)

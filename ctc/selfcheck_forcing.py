"""Self-checks of the forcing hardware path on a simulated rig: the TGA1244 emulator and the DAQ link.

They run the real drivers against the simulated devices (a pty for the TGA1244, a loopback simulator
link for the DAQ); on a real rig they are skipped, since driving speakers is not a self-check.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ctc.selfcheck_result import Check
from foundation.clock import ScaledClock
from foundation.config import RigConfig
from foundation.kulite import volts_from_pressure
from foundation.simlink import SimLinkServer

CHECK_FREQ_HZ = 955.0
CHECK_AMPLITUDE_VPP = 1.0
CHECK_PRESSURE_PA = 400.0


def check_fgen(rig: RigConfig, workdir: Path) -> Check:
    """The TGA1244 driver verifies the emulator's load and unit, sets a channel, turns all off."""

    if not rig.is_simulated:
        return Check("fgen", True, "skipped on a real rig")
    from instruments.tga1244 import TGA1244
    from sim.tga1244 import TGA1244Emulator

    with (
        TGA1244Emulator.from_config(rig.fgen) as emulator,
        TGA1244.open(rig.fgen, emulator.resource_name) as fgen,
    ):
        fgen.set_channel(1, freq_hz=CHECK_FREQ_HZ, amplitude_vpp=CHECK_AMPLITUDE_VPP, output=True)
        out = emulator.outputs()[1]
        fgen.outputs_off()
        off = fgen.confirm_outputs_off()
        ok = fgen.verified and out.output_on and out.amplitude_vpp == CHECK_AMPLITUDE_VPP and off
        return Check(
            "fgen",
            ok,
            f"TGA1244 emulator on {emulator.port}: load/unit verified={fgen.verified}, channel 1 at "
            f"{out.amplitude_vpp:g} Vpp {out.freq_hz:g} Hz, outputs off confirmed={off}",
        )


def check_daq(rig: RigConfig, workdir: Path) -> Check:
    """The simulated DAQ over the link returns a known tone; the Kulite chain gives back its pascals."""

    if not rig.is_simulated:
        return Check("daq", True, "skipped on a real rig")
    from instruments.daq.simlink_backend import SimLinkDaq
    from instruments.kulite import KuliteChain
    from sim.daq import SimDaq

    chain = KuliteChain(rig.sensors)
    first = rig.sensors[0]

    def source(t_s: np.ndarray) -> dict[str, np.ndarray]:
        pressure = CHECK_PRESSURE_PA * np.cos(2 * np.pi * CHECK_FREQ_HZ * t_s)
        return {
            first.channel: volts_from_pressure(
                pressure,
                zero_v=first.zero_v,
                amplifier_gain=first.amplifier_gain,
                sensitivity_mv_per_pa=first.sensitivity_mv_per_pa,
            )
        }

    server = SimLinkServer().start()
    try:
        SimDaq.from_config(rig.daq, ScaledClock(rig.sim.clock_speed if rig.sim else 1.0), source).register(
            server
        )
        daq = SimLinkDaq.connect(*server.address)
        try:
            channels = list(chain.channels)
            timing = daq.configure(
                channels, rig.daq.sample_rate_hz, samples_per_channel=int(rig.daq.sample_rate_hz // 10)
            )
            daq.start()
            volts = daq.read(timing.samples_per_channel, timeout_s=5.0)
        finally:
            daq.close()
    finally:
        server.close()
    pressure = chain.pressures_pa(volts, channels)[:, 0]
    amplitude = float(np.sqrt(2.0) * np.std(pressure))
    ok = abs(amplitude - CHECK_PRESSURE_PA) <= 0.01 * CHECK_PRESSURE_PA
    return Check(
        "daq",
        ok,
        f"{timing.samples_per_channel} samples at {timing.sample_rate_hz:g} Hz (filter delay "
        f"{timing.filter_delay_samples:.1f} samples); {first.name} tone {amplitude:.1f} Pa "
        f"of {CHECK_PRESSURE_PA:g}",
    )


FORCING_CHECKS = [check_fgen, check_daq]

"""The ``flame_monitor`` section: what tells the interlocks that the flame burns while fuel may flow."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, PositiveFloat

from foundation.config.base import Section


class FlameMonitor(Section):
    """Which flame monitor the interlocks poll at their period (``docs/safety.md``, flame monitoring).

    - ``sim``: the simulated rig's flame state over the simulator link (a simulated rig only);
    - ``daq``: a photodiode or UV flame detector on an analog input (``channel``), lit when its voltage
      is above ``threshold_v`` (``polarity = "high"``) or below it (``"low"``), on a second DAQ module
      (``daq_backend``, ``device`` or ``endpoint``; the pressure DAQ's one input task records the runs);
    - ``pressure``: no sensor; a detector from the Kulite pressures recorded during the hot runs
      (broadband combustion noise above ``noise_threshold_pa``), seen only while the DAQ records;
    - ``none``: the operator watches the flame (nothing trips on a flame-out).
    """

    backend: Literal["auto", "sim", "daq", "pressure", "none"] = Field(
        "auto", description="'auto': 'sim' on a simulated rig, else 'none'"
    )
    channel: str = Field("ai4", description="backend 'daq': analog input of the flame detector")
    threshold_v: float = Field(2.5, description="backend 'daq': detector voltage between flame and no flame")
    polarity: Literal["high", "low"] = Field(
        "high", description="backend 'daq': 'high' = flame above threshold"
    )
    daq_backend: Literal["sim", "nidaqmx"] = Field(
        "sim", description="backend 'daq': the second DAQ module's kind (the pressure DAQ's one task records)"
    )
    device: str = Field("Dev2", description="backend 'daq', nidaqmx: the second module's device name")
    endpoint: str = Field(
        "",
        description="backend 'daq', sim: simulator link 'host:port' of the module; empty or 'sim://...': the "
        "simulator started with the rig serves it",
    )
    samples: int = Field(16, ge=1, le=10000, description="backend 'daq': samples averaged per poll")
    noise_threshold_pa: PositiveFloat = Field(
        11.5, description="backend 'pressure': broadband noise RMS above which the flame burns"
    )
    max_age_s: PositiveFloat = Field(
        0.5, description="backend 'pressure': a verdict older than this says nothing (no recent block)"
    )

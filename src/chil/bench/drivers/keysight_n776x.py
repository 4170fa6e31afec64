"""Keysight N7761A/N7762A/N7764A variable optical attenuators (1, 2 or 4 channels).

Commands from the *Keysight N77xx Series Programming Guide* (attenuator commands): per channel
``[n]`` ``:INPut[n]:ATTenuation`` (dB), ``:INPut[n]:WAVelength`` (m; the calibration
wavelength) and ``:OUTPut[n]:STATe`` (shutter: 1 passes light). A new attenuation takes a
moment to settle; ``settle()`` (``*OPC?``) returns when every pending change is done, and chil
calls it after every change before it reads a power meter.
"""

from __future__ import annotations

from pymeasure.instruments import Channel, Instrument, SCPIMixin
from pymeasure.instruments.validators import strict_discrete_set, strict_range

from chil.bench.errors import InstrumentError
from chil.bench.link.session import LinkMixin

__all__ = ["KeysightN776x", "N776xChannel", "N776X_CHANNELS"]

#: model -> channels.
N776X_CHANNELS = {"N7761A": 1, "N7762A": 2, "N7764A": 4}


class N776xChannel(Channel):
    """One attenuator channel ``[n]``."""

    attenuation_dB = Channel.control(
        ":INP{ch}:ATT?",
        ":INP{ch}:ATT %.3f",
        """Control the attenuation, dB (0..max_attenuation_dB).""",
        validator=strict_range,
        values=(0.0, 40.0),
    )

    wavelength_nm = Channel.control(
        ":INP{ch}:WAV?",
        ":INP{ch}:WAV %.6E",
        """Control the calibration wavelength, nm (1260..1640; m on the wire).""",
        validator=strict_range,
        values=(1260.0, 1640.0),
        set_process=lambda v: v * 1e-9,
        get_process=lambda v: v * 1e9,
    )

    shutter_open = Channel.control(
        ":OUTP{ch}:STAT?",
        ":OUTP{ch}:STAT %d",
        """Control the shutter: True passes light, False blocks it.""",
        validator=strict_discrete_set,
        values={True: 1, False: 0},
        map_values=True,
    )


class KeysightN776x(LinkMixin, SCPIMixin, Instrument):
    """N7761A/N7762A/N7764A; ``model`` sets the channel count. Channel ids "1".."4"."""

    #: Attenuation range used for validation, dB (a conservative bound of the data sheet's range).
    max_attenuation_dB = 40.0

    def __init__(self, adapter, name: str = "Keysight N776x", *, model: str = "N7764A", **kwargs):
        if model not in N776X_CHANNELS:
            raise ValueError(f"unknown N776x model {model!r}; choose one of {', '.join(N776X_CHANNELS)}")
        super().__init__(adapter, name, **kwargs)
        self.model = model
        self.attenuators = {str(n): self.add_child(N776xChannel, n) for n in range(1, N776X_CHANNELS[model] + 1)}

    def channel(self, id) -> N776xChannel:
        if str(id) not in self.attenuators:
            raise ValueError(f"{self.name}: no channel {id!r}; the {self.model} has {', '.join(self.attenuators)}")
        return self.attenuators[str(id)]

    def settle(self) -> None:
        """``*OPC?``: wait until every attenuation and shutter change has settled."""
        reply = str(self.complete).strip()
        if reply.lstrip("+") != "1":
            raise InstrumentError(f"{self.name}: *OPC? replied {reply!r}")

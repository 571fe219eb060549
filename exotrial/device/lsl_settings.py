"""The rig file's ``lsl:`` section: what exotrial sends and records over Lab Streaming Layer
(docs/lsl.md). Plain settings, no LSL library: the worker and the rig-file checks read them."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class StreamEntry(_Model):
    """One of the lab's streams to record with every trial, found by its type and name (or its
    ``source_id``); what is given of its channels and rate is checked before each trial."""

    type: str = Field(min_length=1, description="The stream's LSL type, e.g. EMG, Mocap.")
    name: str | None = Field(None, description="The stream's LSL name, e.g. 'Trigno'.")
    source_id: str | None = Field(None, description="The stream's source_id, where its maker "
                                  "gives one (tells two amplifiers of one make apart).")
    channels: int | None = Field(None, gt=0, description="Its channel count, checked.")
    rate_hz: float | None = Field(None, gt=0, description="Its nominal rate, Hz, checked.")
    labels: list[str] | None = Field(None, description="Its channel labels, checked, in order "
                                     "(from the stream's description, desc/channels).")
    unit: str = Field("", description="Its samples' unit where the stream does not say, e.g. V.")
    electrodes: dict[str, str] = Field(
        default_factory=dict, description="EMG: each channel label's electrode site, e.g. "
        "{VL: 'vastus lateralis, right, SENIAM placement'} (the NWB export's electrodes).")

    @property
    def label(self) -> str:
        """How messages name it: ``EMG 'Trigno'``."""
        return f"{self.type} {self.name!r}" if self.name else f"{self.type} stream"


class Cocontraction(_Model):
    """The flexor/extensor pair whose co-contraction index the analysis reports."""

    stream: str = Field(description="The recorded stream's name.")
    flexor: str = Field(description="The flexor's channel label, e.g. BF (biceps femoris).")
    extensor: str = Field(description="The extensor's channel label, e.g. VL.")


class SimulatedEmg(_Model):
    """The simulated rig's EMG amplifier: a process of its own that hears the simulated
    subject's muscle activations and sends surface EMG (lsl/sim_emg.py)."""

    name: str = Field("exotrial-sim-emg", description="Its stream's name.")
    rate_hz: float = Field(2000.0, gt=0, description="Its rate, Hz (Delsys Trigno: 2148).")
    gain_mV: float = Field(1.0, gt=0, description="RMS EMG at full activation, mV.")
    noise_uV: float = Field(5.0, ge=0, description="The amplifier's own noise, µV RMS.")


class LslSettings(_Model):
    """Lab Streaming Layer: exotrial's streams out, the lab's streams in."""

    outlets: bool = Field(False, description="Send the 1 kHz channels and the session's "
                          "markers as LSL streams (LabRecorder records them beside the lab's).")
    record: list[StreamEntry] = Field(default_factory=list, description="The lab's streams "
                                      "to record into every trial's file.")
    cocontraction: Cocontraction | None = Field(None, description="The flexor/extensor pair "
                                                "of the co-contraction index.")
    simulated_emg: SimulatedEmg | None = Field(None, description="Simulated rigs: run the "
                                               "simulated EMG amplifier.")
    resolve_timeout_s: float = Field(2.0, gt=0, description="How long the check before a "
                                     "trial looks for each stream, s.")
    stall_s: float = Field(0.5, gt=0, description="A recorded stream silent this long mid-trial "
                           "has stopped: marked in the file and the operator told.")

    @property
    def wanted(self) -> bool:
        """Whether anything of LSL is asked for (else pylsl is never loaded)."""
        return self.outlets or bool(self.record) or self.simulated_emg is not None

    @model_validator(mode="after")
    def _pair_is_recorded(self) -> LslSettings:
        if self.cocontraction is not None:
            names = [e.name for e in self.record]
            if self.cocontraction.stream not in names:
                raise ValueError(f"cocontraction.stream {self.cocontraction.stream!r} is not "
                                 f"one of record's names {names}")
        return self

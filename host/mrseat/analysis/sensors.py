"""The sensors of the firmware-mode loop: seeded Gaussian noise on each reading, then the value as the firmware
decodes it from its CAN signal (resolution, saturation: mrseat.canmsg), so the in-process loop and the SIL bench
over CAN see the same values. (Moved out of physics/actuated.py: the physics knows no message set.)"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..canmsg import SENSOR_SIGNALS, message_set
from ..config import load_named

SENSOR_KEYS = ("load_N", "stroke_m", "seat_accel_ms2", "coil_current_A")


@dataclass(frozen=True)
class SensorModel:
    """Gaussian noise (seeded) on each sensor the controller reads; the reading is then what the firmware
    decodes from its CAN signal (resolution, saturation: mrseat.canmsg), so the in-process loop and the
    SIL bench over CAN see the same values."""

    seed: int
    load_noise_N: float
    stroke_noise_m: float
    accel_noise_ms2: float
    current_noise_A: float
    config: Path | None = None

    def generator(self) -> np.random.Generator:
        return np.random.default_rng(self.seed)

    def reader(self) -> "SensorReader":
        """A fresh, seeded reading stream for one run."""
        return SensorReader(self)


class SensorReader:
    """One run's sensor readings: the model's seeded noise, drawn in blocks (numpy's Generator gives the same
    sequence whatever the block size), then each value as the firmware decodes it from its CAN signal."""

    BLOCK = 1024  # readings per draw

    def __init__(self, model: SensorModel):
        self.scale = (model.load_noise_N, model.stroke_noise_m, model.accel_noise_ms2, model.current_noise_A)
        self.rng = model.generator()
        messages = message_set(model.config)
        self.codecs = tuple(messages.signal(*SENSOR_SIGNALS[key]) for key in SENSOR_KEYS)
        self.bus_voltage_codec = messages.signal("SENSORS_AUX", "bus_voltage_V")
        self._bus_last: tuple[float, float] = (math.nan, math.nan)  # (sent, read): the supply rarely changes
        self._quantised = tuple(codec.quantised for codec in self.codecs)  # bound once: read() runs every tick
        self.noise: list[list[float]] = []
        self.next = 0

    def read(self, load_N: float, stroke_m: float, seat_accel_ms2: float, coil_current_A: float) -> dict[str, float]:
        if self.next == len(self.noise):
            self.noise = self.rng.standard_normal((self.BLOCK, 4)).tolist()
            self.next = 0
        n_load, n_stroke, n_accel, n_current = self.noise[self.next]
        self.next += 1
        s_load, s_stroke, s_accel, s_current = self.scale
        q_load, q_stroke, q_accel, q_current = self._quantised
        # SENSOR_KEYS in order, unrolled (a tick's Python): value + scale * noise, then the CAN decoding
        return {"load_N": q_load(load_N + s_load * n_load), "stroke_m": q_stroke(stroke_m + s_stroke * n_stroke),
                "seat_accel_ms2": q_accel(seat_accel_ms2 + s_accel * n_accel),
                "coil_current_A": q_current(coil_current_A + s_current * n_current)}

    def bus_voltage(self, bus_voltage_V: float) -> float:
        """The H-bridge supply as the firmware decodes it from SENSORS_AUX: the CAN signal's resolution and
        saturation, no noise (it draws nothing from the noise stream, so the other readings do not change)."""
        sent, read = self._bus_last
        if bus_voltage_V != sent:
            read = self.bus_voltage_codec.quantised(bus_voltage_V)
            self._bus_last = (bus_voltage_V, read)
        return read


def load_sensor_model(config: Path | None = None) -> SensorModel:
    section = load_named("controller/firmware_mode.toml", config).sub("sensors")
    section.check_keys(["seed", "load_noise", "stroke_noise", "accel_noise", "current_noise"])
    return SensorModel(
        seed=section.integer("seed", 0, 2 ** 31 - 1),
        load_noise_N=section.quantity("load_noise", "force", 0.0, 1e4),
        stroke_noise_m=section.quantity("stroke_noise", "length", 0.0, 0.01),
        accel_noise_ms2=section.quantity("accel_noise", "acceleration", 0.0, 100.0),
        current_noise_A=section.quantity("current_noise", "current", 0.0, 1.0),
        config=config,
    )

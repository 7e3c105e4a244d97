"""The stub's battery: current from the flight state, charge integrated, voltage with sag. Pure.

    model = BatteryModel()          # the default quad (ArduCopter SITL's, docs/stub.md)
    pack = BatteryPack(capacity_mah=3300.0)
    amps = model.current_a(FlightLoad(armed=True, on_ground=False, speed_xy_m_s=5.0))
    pack.drain(amps, dt_s)
    pack.remaining_fraction(), pack.voltage_v(model, amps)

Current (A) = the state's base draw, and in the air: hover + a term in horizontal speed + a term
in climb rate (descending draws a little less than hovering). Voltage = the open-circuit voltage
of an N-cell LiPo at the state of charge minus current x internal resistance. Figures and their
sources are in docs/stub.md ("Battery").
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

# Open-circuit voltage of one LiPo cell against its state of charge (fraction): a generic LiPo
# discharge curve (4.20 V full, flat around 3.8 V, steep below 10 %).
_CELL_OCV_V: tuple[tuple[float, float], ...] = (
    (0.00, 3.27), (0.05, 3.40), (0.10, 3.50), (0.20, 3.62), (0.30, 3.70), (0.40, 3.75),
    (0.50, 3.79), (0.60, 3.84), (0.70, 3.90), (0.80, 3.98), (0.90, 4.08), (1.00, 4.20),
)


def cell_open_circuit_v(soc: float) -> float:
    """Open-circuit voltage of one cell at state of charge `soc` (clipped to 0..1)."""
    soc = min(1.0, max(0.0, soc))
    for (s0, v0), (s1, v1) in itertools.pairwise(_CELL_OCV_V):
        if soc <= s1:
            return v0 + (v1 - v0) * (soc - s0) / (s1 - s0)
    return _CELL_OCV_V[-1][1]


@dataclass(frozen=True, slots=True)
class FlightLoad:
    """What the battery sees: armed, on the ground, speeds (m/s; climb positive up)."""

    armed: bool
    on_ground: bool
    speed_xy_m_s: float = 0.0
    climb_m_s: float = 0.0


@dataclass(frozen=True, slots=True)
class BatteryModel:
    """The airframe's electrical figures (A, V, ohm). Defaults: ArduCopter SITL's default quad."""

    # measured on ArduCopter SITL 4.6.2, default copter (docs/stub.md "Battery"): 28.1 A hover,
    # 28.3 A at 5 m/s, 29.9 A climbing at 2 m/s, 27.4 A descending at 1 m/s, 0 A on the ground
    cells: int = 4
    internal_resistance_ohm: float = 0.03
    disarmed_a: float = 0.0
    armed_ground_a: float = 0.0
    hover_a: float = 28.1
    per_speed_xy_a_s_m: float = 0.045  # A per m/s of horizontal speed
    per_climb_a_s_m: float = 0.9  # A per m/s of climb
    per_descent_a_s_m: float = 0.7  # A less per m/s of descent
    min_flying_a: float = 10.0

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"battery figure {name} must be finite and >= 0, got {value}")
        if self.cells < 1:
            raise ValueError(f"battery cells must be >= 1, got {self.cells}")

    def current_a(self, load: FlightLoad) -> float:
        """The current drawn (A) in this flight state."""
        if not load.armed:
            return self.disarmed_a
        if load.on_ground:
            return self.armed_ground_a
        amps = self.hover_a + self.per_speed_xy_a_s_m * abs(load.speed_xy_m_s)
        if load.climb_m_s >= 0.0:
            amps += self.per_climb_a_s_m * load.climb_m_s
        else:
            amps -= self.per_descent_a_s_m * -load.climb_m_s
        return max(self.min_flying_a, amps)

    def full_voltage_v(self) -> float:
        return self.cells * cell_open_circuit_v(1.0)


class BatteryPack:
    """The charge state of one pack. `capacity_mah` <= 0 means unlimited (never drains)."""

    def __init__(self, capacity_mah: float, consumed_mah: float = 0.0) -> None:
        self.capacity_mah = capacity_mah
        self.consumed_mah = consumed_mah

    def drain(self, current_a: float, dt_s: float) -> None:
        """Integrate `current_a` over `dt_s` seconds (1 A for 3.6 s is 1 mAh)."""
        self.consumed_mah += current_a * dt_s / 3.6

    def remaining_fraction(self) -> float:
        if self.capacity_mah <= 0.0:
            return 1.0
        return min(1.0, max(0.0, 1.0 - self.consumed_mah / self.capacity_mah))

    def remaining_mah(self) -> float:
        return self.capacity_mah - self.consumed_mah

    def reset(self, percentage: float) -> None:
        """Set the charge to `percentage` (0..100, clipped) of the capacity (a fresh pack: 100)."""
        fraction = min(100.0, max(0.0, percentage)) / 100.0
        self.consumed_mah = (1.0 - fraction) * max(0.0, self.capacity_mah)

    def voltage_v(self, model: BatteryModel, current_a: float) -> float:
        """Terminal voltage: open-circuit voltage at the charge minus the sag under load."""
        ocv = model.cells * cell_open_circuit_v(self.remaining_fraction())
        return max(0.0, ocv - current_a * model.internal_resistance_ohm)

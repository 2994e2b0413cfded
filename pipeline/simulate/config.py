"""Configuration and summary of a synthetic fleet run."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.simulate.effects import validate_effect_names
from pipeline.simulate.forward import Effect

LOG_FORMATS = ("csv", "csv.gz", "parquet")
FULL_CHARGE_SHARE_FOR_SOC_LIMIT = 0.25


@dataclass(frozen=True)
class SimulationConfig:
    """What to simulate. Every random draw follows from ``seed``.

    Durations in minutes and rates in hertz as named; ``trip_minutes`` is the
    (low, high) range of the target trip duration (the driver ends the trip at
    the route's last stop, so real durations scatter around the target and
    are cut at 1.6 * high, flagged ``cut_at_duration_cap`` in the truth).
    """

    seed: int = 0
    n_vehicles: int = 6
    trips_per_vehicle: int = 5
    sample_rate_hz: float = 1.0
    altitude_noise_m: float = 3.0
    trip_minutes: tuple[float, float] = (10.0, 35.0)
    defects: bool = True
    no_battery_share: float = 0.15
    formats: tuple[str, ...] = ("csv", "csv.gz", "parquet")
    start_date: str = "2026-01-05"
    blank_vehicle_parameters: bool = True
    multi_trip_files: bool = True
    span_days: int = 200  # trips spread from start_date over this many days (winter to summer)
    flat_trip_share: float = 0.25  # share of trips on flat terrain (grade 0)
    speed_noise_kmh: float = 0.5
    gps_position_noise_m: float = 2.0
    voltage_noise_v: float = 0.5
    current_noise_a: float = 0.5
    timestamp_jitter_frac: float = 0.03  # +- share of the sample period (below 1 Hz, of the internal step of 1 s or less the logged states sit on)
    effects: tuple[Effect, ...] = field(default=())  # concealed physics; () is the baseline
    # catalogue ids of concealed effects (effects.py), parameters drawn from the seed on a
    # stream of their own; a comma-separated string and "none" are accepted
    conceal: tuple[str, ...] = ()
    # share of trips starting just charged (SOC 90-97 %); 0 keeps U(45, 95 %) for all trips
    full_charge_share: float = 0.0

    def __post_init__(self) -> None:
        conceal = self.conceal
        if isinstance(conceal, str):
            conceal = conceal.split(",")
        names = [n.strip() for n in conceal if n.strip() and n.strip().lower() != "none"]
        object.__setattr__(self, "conceal", validate_effect_names(names))
        if self.n_vehicles < 1 or self.trips_per_vehicle < 1:
            raise ValueError("n_vehicles and trips_per_vehicle must be >= 1")
        if not 0.2 <= self.sample_rate_hz <= 10.0:
            raise ValueError("sample_rate_hz must lie in [0.2, 10] Hz")
        lo, hi = self.trip_minutes
        if not 1.0 <= lo <= hi:
            raise ValueError("trip_minutes must be (low, high) with 1 <= low <= high")
        if not 0.0 <= self.no_battery_share <= 1.0 or not 0.0 <= self.flat_trip_share <= 1.0:
            raise ValueError("shares must lie in [0, 1]")
        if not self.formats or any(f not in LOG_FORMATS for f in self.formats):
            raise ValueError(f"formats must be a non-empty subset of {LOG_FORMATS}")
        if not 0.0 <= self.timestamp_jitter_frac < 0.5:
            raise ValueError("timestamp_jitter_frac must lie in [0, 0.5)")
        if not 0.0 <= self.full_charge_share <= 1.0:
            raise ValueError("full_charge_share must lie in [0, 1]")
        if self.span_days < 1:
            raise ValueError("span_days must be >= 1")
        dt.date.fromisoformat(self.start_date)

    @property
    def effective_full_charge_share(self) -> float:
        """``full_charge_share``, at least 0.25 when ``regen_soc_limit`` is concealed.

        An SOC limit of 88-95 % only shows on trips that start above it; with
        U(45, 95 %) starts hardly any do. Only the start SOC changes: routes,
        drivers, weather and speed traces stay those of the seed.
        """
        if "regen_soc_limit" in self.conceal:
            return max(self.full_charge_share, FULL_CHARGE_SHARE_FOR_SOC_LIMIT)
        return self.full_charge_share

    def to_json_dict(self) -> dict:
        """The config as JSON-ready values (effects by name)."""
        out = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if name == "effects":
                value = [e.name for e in value]
            elif isinstance(value, tuple):
                value = list(value)
            out[name] = value
        return out


@dataclass(frozen=True)
class SimulationSummary:
    """What a run wrote. ``n_samples`` counts the rows written to log files."""

    out_dir: Path
    truth_dir: Path
    n_files: int
    n_trips: int
    n_samples: int
    files: tuple[Path, ...]

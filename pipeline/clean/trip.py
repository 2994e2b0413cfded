"""Clean one trip: the named rules in order, each counted.

Needs the contract columns of one trip (``pipeline.schema``); returns the
cleaned frame with ``sample_index``, ``segment_id``, ``elapsed_s``, ``dt_s``,
``speed_raw_kmh``, ``speed_mps``, ``accel_mps2`` and the ``flag_*`` columns
added, and the list of cleaning events.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from pipeline.clean import battery, gps, pedals, speed, timestamps
from pipeline.clean.events import CleaningEvent
from pipeline.clean.util import with_series
from pipeline.derive.kinematics import acceleration_mps2, integration_steps_s


@dataclass(frozen=True)
class CleanedTrip:
    frame: pl.DataFrame
    events: list[CleaningEvent]
    sample_rate_hz: float
    has_battery_data: bool


class TripRejected(Exception):
    """A trip with too little usable data to store; the message names the rule."""

    def __init__(self, rule: str, reason: str):
        super().__init__(f"{rule}: {reason}")
        self.rule = rule
        self.reason = reason


MIN_SAMPLES = 10
CONTRACT_RATE_HZ = (1.0, 10.0)
"""The sampling rates the trip-log contract names (``../shared/spec/trip_log_format.md``)."""


MEASURED = (
    "speed_kmh", "throttle_pct", "brake_pct", "latitude_deg", "longitude_deg", "altitude_m",
    "battery_voltage_v", "battery_current_a", "soc_pct", "ambient_temp_c",
)  # fmt: skip


def _columns(frame: pl.DataFrame) -> dict[str, np.ndarray]:
    """The measured channels as float64 arrays with NaN for null, and ``t_us`` (timestamp, us).

    Float64 columns (the contract's dtype) are read as they are: ``to_numpy``
    gives NaN for null, as ``fill_null(nan)`` does, without a query. Columns
    of another dtype are cast and filled in one query.
    """
    cols = {c: frame[c].to_numpy() for c in MEASURED if frame[c].dtype == pl.Float64}
    rest = [c for c in MEASURED if c not in cols]
    if rest:
        cols.update({c: s.to_numpy() for c, s in frame.select(pl.col(rest).cast(pl.Float64).fill_null(np.nan)).to_dict().items()})
    cols["t_us"] = timestamps.epoch_us(frame["timestamp"]).to_numpy()
    return cols


def clean_trip(trip: pl.DataFrame) -> CleanedTrip:
    events: list[CleaningEvent] = []
    trip, ev = timestamps.sort_and_deduplicate(trip)
    events += ev
    if trip.height < MIN_SAMPLES:
        raise TripRejected("trip_too_short", f"{trip.height} samples after de-duplication (need {MIN_SAMPLES})")
    cols = _columns(trip)

    def _col(name: str) -> np.ndarray:
        return cols[name].copy()  # a fresh writable array per use

    t_us = cols["t_us"]
    t_s = (t_us - t_us[0]) / 1e6
    period = timestamps.median_period_s(t_s)
    segment_id, ev, _ = timestamps.segment_gaps(t_s, period)
    events += ev
    rate_hz = 1.0 / period
    if not CONTRACT_RATE_HZ[0] * 0.9 <= rate_hz <= CONTRACT_RATE_HZ[1] * 1.1:
        # kept, not rejected: the physics holds at any rate, but the contract's checks were made for 1-10 Hz
        events.append(
            CleaningEvent(
                "sample_rate_outside_contract", "flagged", trip.height,
                f"logged at {rate_hz:.2f} Hz, outside the contract's {CONTRACT_RATE_HZ[0]:g}-{CONTRACT_RATE_HZ[1]:g} Hz: "
                + (
                    "speed is not low-pass filtered, and accelerations and braking peaks are seen coarsely" if rate_hz < speed.FILTER_FROM_HZ
                    else "accelerations and braking peaks are seen coarsely" if rate_hz < 1 else "kept at its rate"
                ),
            )
        )

    v_in, ev_sign = speed.flip_inverted_sign(_col("speed_kmh"))
    events += [ev_sign] if ev_sign else []
    update_hz = speed.update_rate_hz(v_in, rate_hz)
    # a held speed changes by an update period's worth in one sample: its spike limit is of that period
    v_kmh, v_repaired, ev = speed.repair_speed(v_in, t_s, max(period, 1.0 / update_hz))
    events += ev
    v_mps, ev, fc_hz = speed.lowpass_speed_mps(v_kmh, segment_id, rate_hz, update_hz)
    events.append(ev)
    dt_s = integration_steps_s(t_s, segment_id)
    accel = acceleration_mps2(v_mps, speed.smooth_time_base_s(t_s, segment_id, rate_hz, fc_hz), segment_id)

    thr, brk, conflict, ev = pedals.neutralise_pedal_overlap(_col("throttle_pct"), _col("brake_pct"), t_s)
    events += ev

    lat, lon, gps_filled, ev = gps.clean_positions(_col("latitude_deg"), _col("longitude_deg"), t_s)
    events += ev
    alt, alt_repaired, ev = gps.clean_altitude(_col("altitude_m"), period)
    events += ev
    if (why := speed.dead_speed_reason(v_mps, dt_s, lat, lon, t_s)) is not None:
        raise TripRejected("speed_unusable", why)

    u, i = _col("battery_voltage_v"), _col("battery_current_a")
    soc_in, ev = battery.soc_as_percent(_col("soc_pct"))
    events += ev
    has_battery = battery.has_battery_channels(u, i)
    if has_battery and (ev_units := battery.battery_channels_unusable(u, i)) is not None:
        events.append(ev_units)
        has_battery = False
    if has_battery and (ev_stuck := battery.current_stuck(i, v_mps)) is not None:
        events.append(ev_stuck)
        has_battery = False
    batt_repaired = np.zeros(trip.height, bool)
    if has_battery:
        u, i, batt_repaired, ev = battery.clean_voltage_current(u, i, t_s, period)
        events += ev
        i, ev = battery.check_current_sign(i, v_mps, accel, soc_in, dt_s)
        events += ev
    else:
        u[:] = np.nan
        i[:] = np.nan
    soc, ev = battery.clean_soc(soc_in, i if has_battery else None, dt_s)
    events += ev
    temp, ev = battery.clean_temperature(_col("ambient_temp_c"), t_s)
    events += ev

    def nullable(x):
        return pl.Series(x, nan_to_null=True)  # NaN -> null, as fill_nan(None), without a query

    frame = with_series(
        trip,
        sample_index=pl.Series(np.arange(trip.height, dtype=np.int32)),
        segment_id=pl.Series(segment_id, dtype=pl.Int16),
        elapsed_s=pl.Series(t_s),
        dt_s=pl.Series(dt_s),
        speed_raw_kmh=pl.Series(v_kmh),
        speed_kmh=pl.Series(v_mps * 3.6),
        speed_mps=pl.Series(v_mps),
        accel_mps2=pl.Series(accel),
        throttle_pct=nullable(thr),
        brake_pct=nullable(brk),
        latitude_deg=nullable(lat),
        longitude_deg=nullable(lon),
        altitude_m=nullable(alt),
        battery_voltage_v=nullable(u),
        battery_current_a=nullable(i),
        soc_pct=nullable(soc),
        ambient_temp_c=nullable(temp),
        flag_speed_repaired=pl.Series(v_repaired),
        flag_pedal_conflict=pl.Series(conflict),
        flag_gps_filled=pl.Series(gps_filled),
        flag_altitude_repaired=pl.Series(alt_repaired),
        flag_battery_repaired=pl.Series(batt_repaired),
    )
    return CleanedTrip(frame, events, rate_hz, has_battery)

"""Each cleaning rule, triggered by data made for it, counted and repaired as documented."""

from __future__ import annotations

import datetime as dt

import numpy as np
import polars as pl
import pytest

from pipeline.clean.speed import lowpass_cutoff_hz
from pipeline.clean.trip import TripRejected, clean_trip
from tests.factory import events_by_rule as by_rule
from tests.factory import make_trip


def test_clean_trip_without_defects_only_filters():
    cleaned = clean_trip(make_trip())
    assert set(by_rule(cleaned.events)) == {"speed_lowpass"}
    assert cleaned.frame.height == 600
    assert cleaned.has_battery_data


def test_unsorted_rows_are_sorted_and_counted():
    trip = make_trip()
    shuffled = pl.concat([trip[:100], trip[105:110], trip[100:105], trip[110:]])
    cleaned = clean_trip(shuffled)
    assert by_rule(cleaned.events)["timestamp_unsorted"] == 5  # the rows that came after later ones (it counted the one step back)
    ts = cleaned.frame["timestamp"].dt.epoch("us").to_numpy()
    assert (np.diff(ts) > 0).all()


def test_duplicates_exact_and_conflicting_are_dropped():
    trip = make_trip()
    conflicting = trip[50:52].with_columns(speed_kmh=pl.col("speed_kmh") + 5)
    dup = pl.concat([trip, trip[10:13], conflicting])
    cleaned = clean_trip(dup)
    assert by_rule(cleaned.events)["timestamp_duplicate"] == 5
    assert cleaned.frame.height == 600
    # the first reading of a repeated timestamp is kept
    assert cleaned.frame["speed_raw_kmh"][50] == pytest.approx(trip["speed_kmh"][50])


def test_gap_starts_a_segment_and_is_not_integrated():
    trip = make_trip()
    shifted = trip.with_columns(
        timestamp=pl.when(pl.int_range(pl.len()) >= 300).then(pl.col("timestamp") + dt.timedelta(seconds=120)).otherwise(pl.col("timestamp"))
    )
    cleaned = clean_trip(shifted)
    f = cleaned.frame
    assert by_rule(cleaned.events)["timestamp_gap"] == 1
    assert f["segment_id"].unique().sort().to_list() == [0, 1]
    assert f["dt_s"][299] == 0.0  # no step across the gap
    assert f["dt_s"].sum() == pytest.approx(598.0)


def test_speed_spike_is_removed_and_real_hard_braking_kept():
    n = 400
    speed = np.full(n, 60.0)
    speed[200:] = np.maximum(60.0 - 25.0 * np.arange(n - 200), 0.0)  # 25 km/h/s = 6.9 m/s^2: hard but real
    speed[100] = 160.0  # +100 km/h in one second: impossible
    cleaned = clean_trip(make_trip(n, speed_kmh=speed))
    ev = by_rule(cleaned.events)
    assert ev["speed_spike"] == 1
    raw = cleaned.frame["speed_raw_kmh"].to_numpy()
    assert raw[100] == pytest.approx(60.0, abs=0.5)
    assert raw[201] == pytest.approx(35.0, abs=0.5)
    assert cleaned.frame["flag_speed_repaired"].sum() == 1


def test_speed_out_of_range_is_interpolated():
    speed = np.full(300, 40.0)
    speed[[10, 11]] = [-20.0, 400.0]
    cleaned = clean_trip(make_trip(300, speed_kmh=speed))
    assert by_rule(cleaned.events)["speed_invalid"] == 2
    assert cleaned.frame["speed_raw_kmh"][10] == pytest.approx(40.0)


@pytest.mark.parametrize("rate_hz", [1.0, 2.0, 10.0, 20.0])
def test_lowpass_cutoff_follows_sample_rate_and_removes_noise(rate_hz):
    fc = lowpass_cutoff_hz(rate_hz)
    assert 0 < fc < rate_hz / 2  # a valid digital design at every rate
    n = int(600 * rate_hz)
    t = np.arange(n) / rate_hz
    truth = 50 + 20 * np.sin(t / 60.0)
    noisy = truth + np.random.default_rng(3).normal(0, 1.0, n)
    cleaned = clean_trip(make_trip(n, rate_hz, speed_kmh=noisy))
    err = cleaned.frame["speed_kmh"].to_numpy() - truth
    # White noise of sd 1 km/h keeps about the passband share of its power, fc / Nyquist;
    # the slow truth passes untouched, so the error is that residual noise (10 % margin).
    assert np.sqrt(np.mean(err**2)) < 1.1 * np.sqrt(fc / (rate_hz / 2))
    # Zero phase: a lag tau would leave err ~ -tau dv/dt. On the noise-free signal its
    # least-squares estimate must vanish (a one-way Butterworth would lag ~1/(2 pi fc) s).
    quiet = clean_trip(make_trip(n, rate_hz, speed_kmh=truth)).frame["speed_kmh"].to_numpy()
    dvdt = np.gradient(truth, t)
    tau_s = -np.sum((quiet - truth) * dvdt) / np.sum(dvdt**2)
    assert abs(tau_s) < 0.01


def test_pedal_overlap_long_is_neutralised_short_is_kept():
    n = 300
    thr = np.zeros(n)
    brk = np.zeros(n)
    thr[50:150] = 30.0
    brk[50:150] = 25.0  # 100 s both pressed: seed 000 Fig. 4
    thr[200:202] = 10.0
    brk[200:202] = 10.0  # 1 s overlap: a foot changing pedals
    speed = np.full(n, 40.0)
    cleaned = clean_trip(make_trip(n, throttle_pct=thr, brake_pct=brk, speed_kmh=speed))
    f = cleaned.frame
    assert by_rule(cleaned.events)["pedal_overlap"] == 100
    assert f["throttle_pct"][60] is None and f["brake_pct"][60] is None
    assert f["throttle_pct"][200] == pytest.approx(10.0)
    assert f["flag_pedal_conflict"].sum() == 100
    assert f["speed_raw_kmh"][60] == pytest.approx(40.0)  # speed stays


def test_gps_dropouts_short_filled_long_left():
    trip = make_trip()
    lat = trip["latitude_deg"].to_numpy().copy()
    lon = trip["longitude_deg"].to_numpy().copy()
    lat[100:105] = np.nan
    lon[100:105] = np.nan  # 5 s: filled
    lat[300:360] = np.nan
    lon[300:360] = np.nan  # 60 s: left
    cleaned = clean_trip(trip.with_columns(latitude_deg=pl.Series(lat).fill_nan(None), longitude_deg=pl.Series(lon).fill_nan(None)))
    ev = by_rule(cleaned.events)
    assert ev["gps_dropout_filled"] == 5
    assert ev["gps_dropout_long"] == 60
    f = cleaned.frame
    assert f["latitude_deg"][102] == pytest.approx(trip["latitude_deg"][102], abs=1e-5)  # ~1 m
    assert f["latitude_deg"][330] is None


def test_altitude_spike_removed_by_hampel():
    trip = make_trip()
    alt = trip["altitude_m"].to_numpy().copy() + np.random.default_rng(5).normal(0, 3, 600)
    alt[[150, 400]] += [60.0, -45.0]
    cleaned = clean_trip(trip.with_columns(altitude_m=pl.Series(alt)))
    ev = by_rule(cleaned.events)
    assert ev["altitude_spike"] == 2
    assert cleaned.frame["altitude_m"][150] is None


def test_reversed_current_sign_is_detected_and_flipped():
    trip = make_trip()
    flipped = trip.with_columns(battery_current_a=-pl.col("battery_current_a"))
    cleaned = clean_trip(flipped)
    assert by_rule(cleaned.events)["current_sign_flipped"] == 600
    assert cleaned.frame["battery_current_a"].to_numpy() == pytest.approx(trip["battery_current_a"].to_numpy())


def test_correct_current_sign_is_left_alone():
    cleaned = clean_trip(make_trip())
    assert "current_sign_flipped" not in by_rule(cleaned.events)


def test_voltage_and_current_outliers_interpolated():
    trip = make_trip()
    u = trip["battery_voltage_v"].to_numpy().copy()
    i = trip["battery_current_a"].to_numpy().copy()
    u[[100, 200]] = [0.0, 720.0]
    i[300] = 5000.0
    cleaned = clean_trip(trip.with_columns(battery_voltage_v=pl.Series(u), battery_current_a=pl.Series(i)))
    assert by_rule(cleaned.events)["battery_outlier"] == 3
    f = cleaned.frame
    assert f["battery_voltage_v"][100] == pytest.approx(trip["battery_voltage_v"][100], abs=1.0)
    assert abs(f["battery_current_a"][300]) < 100


@pytest.mark.parametrize(
    ("column", "factor", "hint"),
    [("battery_current_a", 1000.0, "in mA? divided by 1000 the median |I| would be"), ("battery_voltage_v", 1000.0, "in mV?"), ("battery_voltage_v", 1 / 96, "a cell's voltage")],
)
def test_a_battery_channel_in_other_units_drops_the_trips_battery_data(column, factor, hint):
    """A channel out of range on most samples is not repaired sample by sample (an outside
    trial's trip logged in mA had 65 % of its current interpolated and 143 kWh measured on a
    37 kWh pack): the trip is kept as one without battery data, and the event says why."""
    trip = make_trip()
    cleaned = clean_trip(trip.with_columns(pl.col(column) * factor))
    assert not cleaned.has_battery_data
    assert cleaned.frame["battery_current_a"].null_count() == cleaned.frame["battery_voltage_v"].null_count() == 600
    (event,) = [e for e in cleaned.events if e.rule == "battery_units_implausible"]
    assert event.action == "nulled" and event.n_samples == 600 and hint in event.detail, event.detail
    assert "battery_outlier" not in by_rule(cleaned.events)


def test_a_current_stuck_at_zero_while_driving_drops_the_trips_battery_data():
    """A trip logged with 0 A throughout was stored with 0.000 kWh measured over several km, no
    rule spoke, and `fit` trained on it (physics_residual MAPE 0.3 -> 44 % on the other trips)."""
    trip = make_trip()
    cleaned = clean_trip(trip.with_columns(battery_current_a=pl.lit(0.0)))
    assert not cleaned.has_battery_data
    (event,) = [e for e in cleaned.events if e.rule == "battery_current_stuck"]
    assert event.action == "nulled" and "within 0 A (0 A)" in event.detail, event.detail
    # a standing car's current may sit still: a parked trip keeps its data
    parked = clean_trip(trip.with_columns(speed_kmh=pl.lit(0.0), battery_current_a=pl.lit(-3.0), latitude_deg=pl.lit(48.1)))
    assert parked.has_battery_data and "battery_current_stuck" not in by_rule(parked.events)


def test_a_few_outliers_do_not_drop_the_battery_data():
    """Under a fifth of the samples out of range is glitches: interpolated, battery data kept."""
    trip = make_trip()
    i = trip["battery_current_a"].to_numpy().copy()
    i[:100] = 5000.0  # 17 %
    cleaned = clean_trip(trip.with_columns(battery_current_a=pl.Series(i)))
    assert cleaned.has_battery_data and by_rule(cleaned.events)["battery_outlier"] == 100


def test_soc_logged_as_a_fraction_is_scaled_to_percent():
    trip = make_trip()
    cleaned = clean_trip(trip.with_columns(pl.col("soc_pct") / 100.0))
    assert by_rule(cleaned.events)["soc_fraction_scaled"] == 600
    assert np.allclose(cleaned.frame["soc_pct"].to_numpy(), trip["soc_pct"].to_numpy())
    # a trip that really ends near empty is percent, and stays as it is
    low = trip.with_columns(soc_pct=pl.Series(np.linspace(3.0, 0.5, 600)))
    assert "soc_fraction_scaled" not in by_rule(clean_trip(low).events)


def test_soc_against_current_is_flagged():
    trip = make_trip().with_columns(soc_pct=80 + pl.int_range(pl.len()) * 0.01)  # rising while discharging
    cleaned = clean_trip(trip)
    assert "soc_against_current" in by_rule(cleaned.events)


def test_trip_without_battery_channels_is_kept_without_power():
    trip = make_trip().with_columns(battery_voltage_v=pl.lit(None, pl.Float64), battery_current_a=pl.lit(None, pl.Float64))
    cleaned = clean_trip(trip)
    assert not cleaned.has_battery_data
    assert cleaned.frame["battery_current_a"].null_count() == 600


def test_too_short_trip_is_rejected_with_rule():
    with pytest.raises(TripRejected, match="trip_too_short"):
        clean_trip(make_trip(5))


@pytest.mark.parametrize("rate_hz", [2.0, 5.0, 10.0, 20.0])
def test_speed_noise_does_not_become_acceleration_noise(rate_hz):
    """Acceleration noise turns into energy through the unequal drive and regen efficiencies
    (an outside 5 Hz fleet: +2.45 % trip energy with a 1 Hz cut-off, +0.60 % with 0.5 Hz)."""
    n = int(600 * rate_hz)
    t = np.arange(n) / rate_hz
    truth = 50 + 20 * np.sin(t / 60.0)
    noisy = truth + np.random.default_rng(4).normal(0, 0.35, n)  # km/h, a typical wheel-speed signal
    a = clean_trip(make_trip(n, rate_hz, speed_kmh=noisy)).frame["accel_mps2"].to_numpy()
    a_true = np.gradient(truth / 3.6, t)
    inner = slice(int(10 * rate_hz), n - int(10 * rate_hz))  # away from the ends' padding
    assert np.std(a[inner] - a_true[inner]) < 0.1  # m/s^2; a 1 Hz cut-off gave 0.15-0.2 at 5-20 Hz


@pytest.mark.parametrize("rate_hz", [5.0, 10.0, 20.0])
def test_cutoff_adapts_to_the_measured_speed_noise(rate_hz):
    from pipeline.clean.speed import speed_noise_sd_mps

    n = int(900 * rate_hz)
    t = np.arange(n) / rate_hz
    truth = 50 + 20 * np.sin(t / 60.0) + 8 * np.sin(t / 7.0)  # km/h, accelerations up to ~0.5 m/s^2
    seg = np.zeros(n, int)
    for sd_kmh in (0.2, 0.5):
        noisy = truth + np.random.default_rng(5).normal(0, sd_kmh, n)
        assert speed_noise_sd_mps(noisy / 3.6, seg) * 3.6 == pytest.approx(sd_kmh, rel=0.1)
    detail = {e.rule: e.detail for e in clean_trip(make_trip(n, rate_hz, speed_kmh=truth + np.random.default_rng(5).normal(0, 0.5, n))).events}["speed_lowpass"]
    import re

    assert "cut-off 1.00 Hz" not in detail, detail
    assert float(re.search(r"speed noise ([0-9.]+) km/h", detail).group(1)) == pytest.approx(0.5, abs=0.05), detail
    clean = {e.rule: e.detail for e in clean_trip(make_trip(n, rate_hz, speed_kmh=truth)).events}["speed_lowpass"]
    assert "cut-off 1.00 Hz" in clean, clean  # a clean signal keeps the driving's full bandwidth


@pytest.mark.parametrize("rate_hz", [0.2, 0.5])
def test_speed_logged_slower_than_0_75_hz_is_not_low_passed(rate_hz):
    """A log at 0.2 Hz changes speed by several m/s between samples as the car drives; a
    low-pass at 0.6 of Nyquist takes that driving out (and the energy of its accelerations)."""
    n = int(1800 * rate_hz)
    t = np.arange(n) / rate_hz
    speed = 50 + 20 * np.sin(t / 60.0) + 15 * np.sin(t / 9.0)  # km/h: periods of 57 s, near Nyquist at 0.2 Hz
    cleaned = clean_trip(make_trip(n, rate_hz, speed_kmh=speed))
    f = cleaned.frame
    np.testing.assert_allclose(f["speed_mps"].to_numpy(), f["speed_raw_kmh"].to_numpy() / 3.6)
    event = {e.rule: e for e in cleaned.events}["speed_lowpass"]
    assert event.n_samples == 0 and "not filtered" in event.detail
    # the accelerations are the raw central differences, against the raw times
    v = f["speed_raw_kmh"].to_numpy() / 3.6
    np.testing.assert_allclose(f["accel_mps2"].to_numpy()[1:-1], (v[2:] - v[:-2]) / (2.0 / rate_hz), rtol=1e-6, atol=1e-9)


def test_timestamp_jitter_does_not_become_acceleration_noise():
    """Samples taken at jittered times (12 ms sd at 10 Hz): the speed filter works on the sample
    index, so the acceleration must be taken against a time base filtered the same way; against
    the raw times every central difference was off by about 8.5 % (an outside 10 Hz fleet: +1 %
    of trip energy through the drive / regen kink while coasting)."""
    import datetime as dt

    from tests.factory import T0

    rate_hz, n = 10.0, 6000
    rng = np.random.default_rng(6)
    t = np.sort(np.arange(n) / rate_hz + rng.normal(0, 0.012, n))
    truth_kmh = 50 + 20 * np.sin(t / 60.0) + 8 * np.sin(t / 7.0)
    trip = make_trip(n, rate_hz, speed_kmh=truth_kmh, timestamp=[T0 + dt.timedelta(seconds=float(x)) for x in t])
    f = clean_trip(trip).frame
    elapsed = f["elapsed_s"].to_numpy()
    a_true = (20 / 60.0 * np.cos(elapsed / 60.0) + 8 / 7.0 * np.cos(elapsed / 7.0)) / 3.6
    inner = slice(100, n - 100)
    err = f["accel_mps2"].to_numpy()[inner] - a_true[inner]
    assert np.std(err) < 0.01, np.std(err)  # m/s^2; against the raw times: 0.03


@pytest.mark.parametrize(("rate_hz", "flagged"), [(0.5, True), (1.0, False), (10.0, False), (20.0, True)])
def test_a_rate_outside_the_contracts_1_to_10_hz_is_flagged_not_rejected(rate_hz, flagged):
    """The contract names 1-10 Hz. A 0.5 Hz log is kept (the physics holds at any rate), but the
    trip says it was logged off the contract, so a reader of cleaning_events (and the ingest
    summary) knows its accelerations and braking peaks were seen coarsely."""
    cleaned = clean_trip(make_trip(int(600 * rate_hz), rate_hz))
    events = {e.rule: e for e in cleaned.events}
    assert ("sample_rate_outside_contract" in events) is flagged, list(events)
    if flagged:
        assert f"{rate_hz:.2f} Hz" in events["sample_rate_outside_contract"].detail
        assert events["sample_rate_outside_contract"].action == "flagged"


def test_a_cold_pack_sagging_with_its_current_is_not_an_outlier():
    """U = Voc - R I with R so high (a cold pack) that hard accelerations pull the voltage 20 % below
    its neighbours: the current explains the sag, so nothing is replaced; a glitch beside it
    still is."""
    trip = make_trip(600, seed=3)
    i = trip["battery_current_a"].to_numpy().copy()
    i[::20] += 250.0  # hard accelerations, one sample each
    u = 380.0 - 0.3 * i  # 0.3 ohm: 250 A more is 75 V, 20 % of the pack
    u[105] = 0.5 * u[105]  # and a voltage glitch at an ordinary current
    cleaned = clean_trip(trip.with_columns(battery_voltage_v=pl.Series(u), battery_current_a=pl.Series(i)))
    assert by_rule(cleaned.events).get("battery_outlier") == 1, cleaned.events
    f = cleaned.frame
    assert f["battery_voltage_v"][40] == pytest.approx(u[40])  # the sag is kept as measured
    assert f["battery_voltage_v"][105] == pytest.approx(u[104], rel=0.02)


def test_a_sag_is_kept_with_the_current_sign_reversed_too():
    """The sag rule runs before the current-sign rule: with the logger's current the wrong way
    round the slope is negative, and the signed slope still explains the sag (a review found the
    clamp at 0 replaced every sag, and erased the current peaks with them)."""
    trip = make_trip(600, seed=3)
    i = trip["battery_current_a"].to_numpy().copy()
    i[::20] += 250.0
    u = 380.0 - 0.3 * i
    u[105] = 0.5 * u[105]
    cleaned = clean_trip(trip.with_columns(battery_voltage_v=pl.Series(u), battery_current_a=pl.Series(-i)))
    assert by_rule(cleaned.events).get("battery_outlier") == 1, cleaned.events
    assert cleaned.frame["battery_voltage_v"][40] == pytest.approx(u[40])


def test_a_speed_logged_with_its_sign_inverted_is_made_positive():
    """A trial's inverted speed channel was "repaired" sample by sample into 0 km/h (nothing valid
    to interpolate from): a 15.6 km trip stored at 0 km and trained on."""
    trip = make_trip()
    cleaned = clean_trip(trip.with_columns(speed_kmh=-pl.col("speed_kmh")))
    ev = by_rule(cleaned.events)
    assert ev["speed_sign_flipped"] == 600 and "speed_invalid" not in ev
    reference = clean_trip(trip).frame
    assert (cleaned.frame["speed_mps"] * cleaned.frame["dt_s"]).sum() == pytest.approx((reference["speed_mps"] * reference["dt_s"]).sum(), rel=1e-9)


def test_a_dead_speed_channel_on_a_trip_the_gps_sees_driven_is_rejected_by_name():
    trip = make_trip(900)
    gps_km = (trip["latitude_deg"][-1] - trip["latitude_deg"][0]) * 111.195  # the factory drives due north
    with pytest.raises(TripRejected) as err:
        clean_trip(trip.with_columns(speed_kmh=pl.lit(0.0)))
    assert err.value.rule == "speed_unusable" and f"GPS positions travel {gps_km:.1f} km" in err.value.reason, err.value.reason


def test_a_parked_trip_with_gps_noise_keeps_its_zero_speed():
    """Standing an hour with the heater on: 3 m of GPS noise is no travel."""
    n = 3600
    rng = np.random.default_rng(1)
    parked = make_trip(
        n, speed_kmh=np.zeros(n), latitude_deg=48.1 + rng.normal(0, 3, n) / 111_000, longitude_deg=11.5 + rng.normal(0, 3, n) / 74_000,
    )
    cleaned = clean_trip(parked)
    assert "speed_sign_flipped" not in by_rule(cleaned.events) and cleaned.frame.height == n


def test_one_soc_glitch_does_not_keep_a_fraction_from_being_scaled():
    """0.545, 55.0, 0.545: the trip was stored at 0.5 % SOC, no rule spoke."""
    soc = (make_trip()["soc_pct"] / 100.0).to_numpy().copy()
    soc[400] = 55.0
    cleaned = clean_trip(make_trip(soc_pct=soc))
    ev = by_rule(cleaned.events)
    assert ev["soc_fraction_scaled"] == 600 and ev["soc_out_of_range"] == 1
    out = cleaned.frame["soc_pct"].to_numpy()
    assert 70 < np.nanmin(out) and np.nanmax(out) <= 80.0 and np.isnan(out[400])


@pytest.mark.parametrize("fahrenheit", [56.0, 59.0, 77.0])
def test_a_trip_logged_in_fahrenheit_is_left_without_a_temperature_not_repaired(fahrenheit):
    """56 degF was stored as 55.9 degC; 59 degF +- 1 had its samples above 60 "interpolated" from the
    others (58.7 degC); 77 degF was reported interpolated and stored null."""
    rng = np.random.default_rng(0)
    cleaned = clean_trip(make_trip(ambient_temp_c=fahrenheit + rng.uniform(-1, 1, 600)))
    (event,) = [e for e in cleaned.events if e.rule.startswith("ambient_temp")]
    assert (event.rule, event.action) == ("ambient_temp_implausible", "nulled") and "in degF?" in event.detail
    assert cleaned.frame["ambient_temp_c"].null_count() == 600
    # a hot day's few sensor glitches are still glitches
    hot = np.full(600, 38.0)
    hot[[5, 6]] = 85.0
    ev = by_rule(clean_trip(make_trip(ambient_temp_c=hot)).events)
    assert ev == {**ev, "ambient_temp_out_of_range": 2} and "ambient_temp_implausible" not in ev


def test_a_block_delivered_late_is_counted_by_its_rows():
    trip = make_trip(1133)
    late = pl.concat([trip[:600], trip[630:660], trip[600:630], trip[660:]])
    cleaned = clean_trip(late)
    assert by_rule(cleaned.events)["timestamp_unsorted"] == 30 and "timestamp_clock_step" not in by_rule(cleaned.events)
    assert cleaned.frame["timestamp"].to_list() == trip["timestamp"].to_list()


def test_a_clock_stepped_back_is_re_timed_in_file_order_not_interleaved():
    """A 30 s step back (plus 3 ms, as a real clock's is never whole) at row 600: sorted, rows
    570-629 alternated between two stretches of driving a few ms apart, and nothing said so."""
    trip = make_trip(1133)
    shift = np.where(np.arange(trip.height) >= 600, -30_003_000, 0)
    stepped = trip.with_columns(pl.col("timestamp") + pl.Series(shift).cast(pl.Duration("us")))
    cleaned = clean_trip(stepped)
    ev = {e.rule: e for e in cleaned.events}
    assert "timestamp_unsorted" not in ev and "timestamp_duplicate" not in ev
    assert "30.0 s at data row 601" in ev["timestamp_clock_step"].detail
    f = cleaned.frame
    assert f.height == trip.height and (np.diff(f["timestamp"].dt.epoch("us").to_numpy()) > 0).all()
    # the samples in the file's order, so the speed has no zig-zag
    np.testing.assert_array_equal(f["speed_raw_kmh"].to_numpy()[560:640], clean_trip(trip).frame["speed_raw_kmh"].to_numpy()[560:640])


@pytest.mark.parametrize("kind", ["held", "lines"])
def test_a_1_hz_speed_logged_at_10_hz_is_filtered_as_1_hz(kind):
    """A trial's 10 Hz copy of a 1 Hz trip (values held, or straight lines between them) read as
    noise-free 10 Hz: a 1 Hz cut-off kept the steps, baseline energy +8 % (held) and +3 % (lines)."""
    one = make_trip(900, seed=2)
    t1 = np.arange(900.0)
    t10 = np.arange(0, 899.0, 0.1)
    v1 = one["speed_kmh"].to_numpy()
    v10 = v1[np.searchsorted(t1, t10, side="right") - 1] if kind == "held" else np.interp(t10, t1, v1)
    ten = make_trip(t10.size, rate_hz=10.0, seed=2, speed_kmh=v10)
    ref, got = clean_trip(one), clean_trip(ten)
    (lp,) = [e for e in got.events if e.rule == "speed_lowpass"]
    assert "updated at 1.00 Hz" in lp.detail and "cut-off 0.30 Hz" in lp.detail, lp.detail
    assert "speed_spike" not in by_rule(got.events)

    def positive_work(f):  # kinetic energy the speed changes put in, per kg [J/kg]
        a, v, dt_ = (f[c].to_numpy() for c in ("accel_mps2", "speed_mps", "dt_s"))
        return float(np.sum(np.clip(a * v, 0, None) * dt_))

    assert positive_work(got.frame) == pytest.approx(positive_work(ref.frame), rel=0.05)
    # a speed truly sampled at 10 Hz keeps its own cut-off
    native = clean_trip(make_trip(9000, rate_hz=10.0, seed=2))
    assert "updated at" not in next(e for e in native.events if e.rule == "speed_lowpass").detail


def test_a_trip_without_any_ambient_temperature_is_flagged():
    """The column is required, but a logger may leave it empty: it passed without a word."""
    cleaned = clean_trip(make_trip(ambient_temp_c=np.full(600, np.nan)))
    (event,) = [e for e in cleaned.events if e.rule.startswith("ambient_temp")]
    assert (event.rule, event.action, event.n_samples) == ("ambient_temp_missing", "flagged", 600)
    assert "cabin heating" in event.detail
    assert not [e for e in clean_trip(make_trip()).events if e.rule.startswith("ambient_temp")]

"""The torque powertrain (physics part of physics_residual where motor torque is logged) and the fit's use of logged HVAC power."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.models import fit as fit_module
from pipeline.models.baseline import VehicleParameters, baseline_battery_power_w
from pipeline.models.residual import TorquePowertrain, fit_torque_powertrain, torque_battery_power_w

# BMW i3-like drive line: gear ratio 9.665, wheel radius 0.35 m, eta_drive 0.93, eta_regen 0.90.
GEAR_PER_RADIUS = 9.665 / 0.35


def test_torque_power_by_hand():
    p = TorquePowertrain(30.0, 28.0, 800.0, 0)
    # traction: 30 /m * 100 N m * 10 m/s + 800 W; regen: 28 /m * (-50 N m * 10 m/s) + 800 W + 1000 W logged
    assert torque_battery_power_w(np.array([100.0, -50.0]), 10.0, p, np.array([0.0, 1000.0])) == pytest.approx([30_800.0, -12_200.0])
    assert float(torque_battery_power_w(0.0, 0.0, p)) == 800.0  # standing: constant load only


def test_fit_recovers_the_drive_line_products():
    """k_traction = G / (r eta_drive), k_regen = G eta_regen / r, independently computed from the truth."""
    rng = np.random.default_rng(1)
    n = 5000
    torque = rng.uniform(-120.0, 200.0, n)
    speed = rng.uniform(0.0, 30.0, n)
    aux = rng.uniform(0.0, 3000.0, n)
    shaft = torque * speed * GEAR_PER_RADIUS
    power = np.where(shaft >= 0, shaft / 0.93, shaft * 0.90) + 600.0 + aux + rng.normal(0.0, 300.0, n)
    p = fit_torque_powertrain(torque, speed, power, np.full(n, 0.1), aux)
    assert p.traction_per_m == pytest.approx(GEAR_PER_RADIUS / 0.93, rel=0.005)
    assert p.regen_per_m == pytest.approx(GEAR_PER_RADIUS * 0.90, rel=0.005)
    assert p.constant_w == pytest.approx(600.0, abs=30.0)


def test_fit_refuses_too_few_samples_or_one_direction():
    t = np.linspace(1.0, 100.0, 1000)
    assert fit_torque_powertrain(t, np.full(t.size, 10.0), t * 300.0, np.ones(t.size)) is None  # never regen
    assert fit_torque_powertrain(t[:100] - 50, np.full(100, 10.0), t[:100], np.ones(100)) is None  # too few samples
    nulls = np.full(t.size, np.nan)
    assert fit_torque_powertrain(nulls, nulls, nulls, np.ones(t.size)) is None


def _vehicle(known: dict, free: tuple, logs_aux: bool, n_trips: int = 4, n: int = 1800):
    """Trips of one vehicle under the baseline with a true mass and, optionally, a logged HVAC load."""
    rng = np.random.default_rng(3)
    true = VehicleParameters(1500.0, 0.010, 0.60, 0.90, 0.70, 300.0)
    t = np.arange(n, dtype=float)
    v = np.concatenate([np.clip(12 + 8 * np.sin(t / (40 + 15 * k)) + 6 * np.sin(t / 9.0), 0, None) for k in range(n_trips)])
    a = np.gradient(v)
    hvac = np.concatenate([np.full(n, 500.0 * k) for k in range(n_trips)])
    power = baseline_battery_power_w(v, a, np.zeros(v.size), true) + (hvac if logs_aux else 0.0) + rng.normal(0.0, 100.0, v.size)
    dt = np.ones(v.size)
    dt[n - 1 :: n] = 0.0
    s = {
        "speed_mps": v, "grade_pct": np.zeros(v.size), "altitude_smooth_m": np.zeros(v.size), "battery_power_w": power,
        "dt_s": dt, "segment_id": np.zeros(v.size), "elapsed_s": np.tile(t, n_trips),
        "aux_power_w": hvac if logs_aux else np.full(v.size, np.nan),
    }
    keys = np.repeat([f"v/t{k}" for k in range(n_trips)], n)
    vd = fit_module._VehicleData("v", np.arange(v.size), keys, known, free, {}, [])
    return vd, s, hvac


def test_stored_auxiliary_power_includes_the_logged_hvac_mean():
    """identify_vehicle takes the logged HVAC load out; the baseline's constant P_aux must hold it again (300 W + mean 750 W)."""
    known = {"mass_kg": 1500.0, "rolling_coefficient": 0.010, "drag_area_m2": 0.60, "drivetrain_efficiency": 0.90, "regen_efficiency": 0.70, "auxiliary_power_w": None}
    vd, s, hvac = _vehicle(known, ("auxiliary_power_w",), logs_aux=True)
    ident = fit_module._identify(vd, s, np.ones(hvac.size, bool))
    assert ident.parameters.auxiliary_power_w == pytest.approx(300.0 + hvac.mean(), abs=30.0)
    lo, hi = ident.intervals["auxiliary_power_w"]
    assert lo < ident.parameters.auxiliary_power_w < hi


def test_mass_identified_when_the_table_mass_drives_an_efficiency_to_its_bound():
    """A table mass a third below the mass moved: with it fixed, regen efficiency runs to 1; the refit frees the mass.

    Scaling m, CdA and eta_drive by 1000 / 1500 and eta_regen by 1500 / 1000 leaves battery
    power unchanged, so the fixed-mass fit wants eta_regen = 0.70 * 1.5 = 1.05, past its bound.
    """
    known = {"mass_kg": 1000.0, "rolling_coefficient": None, "drag_area_m2": None, "drivetrain_efficiency": None, "regen_efficiency": None, "auxiliary_power_w": None}
    free = ("rolling_coefficient", "drag_area_m2", "drivetrain_efficiency", "regen_efficiency", "auxiliary_power_w")
    vd, s, _ = _vehicle(known, free, logs_aux=False)
    first = fit_module._identify_once(vd, s, np.ones(vd.rows.size, bool), free, {})
    ident = fit_module._identify(vd, s, np.ones(vd.rows.size, bool))
    assert any(w.startswith("regen_efficiency stopped at its bound") for w in first.warnings)
    p = ident.parameters
    assert p.source["mass_kg"] == "identified" and p.source["drivetrain_efficiency"] == "default"
    assert p.drivetrain_efficiency == fit_module.NOMINAL_DRIVETRAIN_EFFICIENCY
    assert p.mass_kg >= 1000.0
    # eta_drive taken as 0.90, the true value: the mass comes out near the true 1500 kg
    assert p.mass_kg == pytest.approx(1500.0, rel=0.10)
    assert "mass identified instead" in ident.warnings[0]

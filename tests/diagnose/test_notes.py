"""Notes a finding carries about what else its signature could be."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.diagnose.run import _note_mass_signature


def _speed_only_powertrain():
    return SimpleNamespace(effect="powertrain_loss", parameters={"idle_w": 0.0, "copper_w_per_kn2": 0.0, "speed_w_per_mps": 22.0}, explanation="powertrain losses")


@pytest.mark.parametrize("period_s, slow", [(1.0, False), (0.2, False), (2.0, True)])
def test_a_speed_only_powertrain_loss_on_a_slow_log_says_it_may_be_the_gaps(period_s, slow):
    """0.5 Hz fleets with a concealed rolling_speed (two seeds of five) add a powertrain loss of
    its speed term alone that the same fleets at 1 Hz do not: logged that slowly, the report says
    so; at 1 Hz or faster it keeps only the table-check note."""
    pt = _speed_only_powertrain()
    _note_mass_signature([pt], period_s)
    assert "check the table's rolling_resistance_coefficient and curb_mass_kg" in pt.explanation
    assert ("speed changes between samples leave unseen" in pt.explanation) is slow
    if slow:
        assert f"logged every {period_s:.1f} s" in pt.explanation


def test_a_full_powertrain_loss_gets_no_note():
    pt = SimpleNamespace(effect="powertrain_loss", parameters={"idle_w": 230.0, "copper_w_per_kn2": 166.0, "speed_w_per_mps": 38.0}, explanation="powertrain losses")
    _note_mass_signature([pt], 2.0)
    assert pt.explanation == "powertrain losses"


def test_an_idle_only_powertrain_loss_says_it_may_be_the_tables_aux_power():
    """A null fleet whose table states every auxiliary_power_w 150 W low came back as an idle loss
    of 142 W with no speed or copper part: the same constant as a wrong table, and said to be."""
    pt = SimpleNamespace(effect="powertrain_loss", parameters={"idle_w": 141.7, "copper_w_per_kn2": 0.0, "speed_w_per_mps": 0.0}, explanation="powertrain losses")
    _note_mass_signature([pt], 1.0)
    assert "a constant 142 W drawn moving and standing" in pt.explanation and "auxiliary_power_w too low in the vehicle table" in pt.explanation


def test_confusable_candidates_tied_on_held_out_gain_go_by_trip_energy():
    """A heater and a cold rolling loss 0.02 % of held-out gain apart (an outside van fleet): the
    power fit cannot tell them apart, so the one with the lower held-out trip MAPE is named
    first. Apart by more than the margin, or with weaker evidence, the order stands."""
    from types import SimpleNamespace as NS

    from pipeline.diagnose.run import _confusable_tie

    def cand(effect, gain, p, mape):
        return (NS(effect=effect, per_trip=False), None, None, NS(pred=mape), gain, 0.0, p)

    def order(*cands, p_tier=1e-2):
        eligible = list(cands)
        _confusable_tie(eligible, lambda term: ("folds", None), lambda pred: {"trip_energy_mape_pct": pred}, p_tier)
        return [c[0].effect for c in eligible]

    heater, rolling = cand("auxiliary_load", 0.94, 5e-4, 1.94), cand("rolling_temperature", 0.92, 4.5e-3, 1.81)
    assert order(heater, rolling) == ["rolling_temperature", "auxiliary_load"]
    assert order(heater, cand("rolling_temperature", 0.70, 4.5e-3, 1.81)) == ["auxiliary_load", "rolling_temperature"]
    assert order(heater, rolling, p_tier=1e-3) == ["auxiliary_load", "rolling_temperature"]
    assert order(heater, cand("rolling_temperature", 0.92, 4.5e-3, 1.92)) == ["auxiliary_load", "rolling_temperature"]
    assert order(heater, cand("rolling_speed", 0.93, 1e-3, 1.0)) == ["auxiliary_load", "rolling_speed"]  # not a confusable pair


def test_a_heater_the_standing_vehicle_does_not_draw_goes_behind_the_cold_rolling_loss():
    """Where the vehicle stands, a heater candidate adds 540 W (held out) but the residual there
    is about 0 W: the excess is a cold rolling loss, which goes first. A heater whose standing
    residual carries its power keeps its place."""
    from types import SimpleNamespace as NS

    from pipeline.diagnose.run import _heater_absent_at_standstill

    n = 60  # 10 s blocks: 40 standing, 20 moving, on 6 trips
    block_v = np.where(np.arange(n) < 40, 0.0, 12.0)
    before = NS(pred=np.zeros(n))

    def case(standing_residual_w):
        y = np.where(block_v < 0.2, standing_residual_w, 1200.0)
        blocks = NS(y=y, fold=np.zeros(n, int), dur=np.full(n, 10.0), trip=np.arange(n) % 6)
        heater = (NS(effect="auxiliary_load", per_trip=False), None, None, NS(pred=np.full(n, 540.0)), 0.49, 0.0, 1e-3)
        rolling = (NS(effect="rolling_temperature", per_trip=False), None, None, NS(pred=np.where(block_v < 0.2, 0.0, 1100.0)), 0.31, 0.0, 1e-3)
        eligible = [heater, rolling]
        got = _heater_absent_at_standstill(eligible, lambda term: ("folds", before), blocks, block_v)
        return [c[0].effect for c in eligible], got

    order, got = case(9.0)
    assert order == ["rolling_temperature", "auxiliary_load"] and got == (540.0, 9.0)
    order, got = case(500.0)
    assert order == ["auxiliary_load", "rolling_temperature"] and got is None


def test_identified_parameters_say_what_they_can_hide_and_which_sit_at_a_bound():
    """With the vehicle table blank, an outside trial's rolling_speed went into the identified Cr
    and CdA and nothing was found; the truck's aux sat at 1.6e-13 W at its bound, shown as
    '1.583e-13 (identified)'. The report now says both."""
    import polars as pl

    from pipeline.diagnose.report import _absorbed_by_identification
    from pipeline.diagnose.run import _parameter_sources

    warnings = "drag_area_m2 stopped at its bound 6: the baseline cannot explain the data with a physical value; auxiliary_power_w stopped at its bound 1.583e-13: ..."
    params = pl.DataFrame({
        "vehicle_id": ["TRK"] * 3, "parameter": ["auxiliary_power_w", "drag_area_m2", "rolling_coefficient"],
        "value": [1.583e-13, 6.0, 0.00852], "source": ["identified"] * 3, "warnings": [warnings] * 3,
    })
    assert _parameter_sources(params) == {"TRK": ["auxiliary_power_w 0 (identified, at its bound)", "drag_area_m2 6 (identified, at its bound)", "rolling_coefficient 0.00852 (identified)"]}
    text = _absorbed_by_identification({"rolling_coefficient", "drag_area_m2"})
    assert "`rolling_speed`" in text and "`auxiliary_load`" not in text
    assert "`auxiliary_load`" in _absorbed_by_identification({"auxiliary_power_w"})
    assert _absorbed_by_identification(set()) == ""


def test_a_density_scale_air_cannot_have_is_flagged():
    """1.55 times p / (R T)'s departure (an outside trial's cold-rolling fleet, table blank) is not air."""
    from pipeline.diagnose.terms import TERM_BY_EFFECT

    term = TERM_BY_EFFECT["air_density"]
    ctx = {"altitude_m": 581.0}
    assert "which air cannot do" in term.explanation(term.parameters({"scale": 1.545}, None, ctx))
    assert "which air cannot do" not in term.explanation(term.parameters({"scale": 1.02}, None, ctx))


def test_a_fleet_wide_finding_carried_by_one_vehicle_says_so():
    """The eighth outside generator's cutoff fleet: one fleet-wide cutoff at 18.5 km/h, 100 % of
    its held-out gain on the 13 t bus (true cutoffs 12 / 9 / 10 km/h), the van's own error worse."""
    from pipeline.diagnose import select as sel
    from pipeline.diagnose.run import _carried_by_note, gain_by_vehicle

    def score(trip_sse):
        t = np.asarray(trip_sse, float)
        return sel.Score(float(t.sum()), t, np.zeros(0))

    trips = np.array(["BUS1", "BUS1", "CAR1", "CAR1", "VAN1", "VAN1"])
    before, after = score([500.0, 500.0, 10.0, 10.0, 20.0, 20.0]), score([466.0, 466.0, 9.67, 9.67, 20.26, 20.26])
    by_vehicle = gain_by_vehicle(before, after, trips)
    assert by_vehicle["BUS1"] == {"improvement_pct": 6.8, "share_of_improvement_pct": 99.8}
    assert by_vehicle["CAR1"]["improvement_pct"] == 3.3 and by_vehicle["VAN1"]["improvement_pct"] == -1.3
    note = _carried_by_note(by_vehicle, per_vehicle=False)
    assert note.startswith("100 % of the held-out gain is on BUS1's trips (6.8 % of its own error)")
    assert "on VAN1 it improves the held-out error by under 0.5 %" in note and "CAR1" not in note.split(";")[1]
    assert _carried_by_note(by_vehicle, per_vehicle=True) == ""  # a per-vehicle term speaks for each vehicle itself
    assert gain_by_vehicle(before, after, np.array(["BUS1"] * 6)) == {}  # one vehicle: nothing to split

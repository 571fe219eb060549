"""Schedule expansion: the paper's protocol, and properties of any valid protocol."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exotrial.kernel.schedule import SWITCH_TOLERANCE_S, ic_at
from exotrial.protocol import (
    CatchType,
    Condition,
    Protocol,
    expand,
    expected_duration_s,
    load_protocol,
)
from exotrial.protocol.models import AssistBlock, CalibrationBlock
from exotrial.protocol.schedule import calibration_ramp
from tests.conftest import PAPER_PROTOCOL


@pytest.fixture(scope="module")
def paper():
    p = load_protocol(PAPER_PROTOCOL)
    return p, expand(p)


def test_paper_order_and_counts(paper):
    _, plans = paper
    conds = [pl.condition for pl in plans]
    assert conds[0] is Condition.PREFERRED
    order = [c for i, c in enumerate(conds) if i == 0 or c != conds[i - 1]]
    assert order == [Condition.PREFERRED, Condition.UNCOUPLED, Condition.BASELINE,
                     Condition.CALIBRATION, Condition.ASSIST]
    assert conds.count(Condition.UNCOUPLED) == 5 and conds.count(Condition.BASELINE) == 5
    assert conds.count(Condition.ASSIST) == 11
    assert [pl.seq for pl in plans] == list(range(len(plans)))


def test_paper_catch_trials(paper):
    _, plans = paper
    assist = [pl for pl in plans if pl.condition is Condition.ASSIST]
    by_index = {pl.index: pl for pl in assist}
    ic = -0.14
    for n in (4, 8):
        prof = by_index[n].ic_profile(ic)
        assert by_index[n].catch is CatchType.IC_OFF_WINDOW and by_index[n].duration_s == 30.0
        assert ic_at(prof, 14.999) == ic and ic_at(prof, 15.0) == 0.0
        assert ic_at(prof, 22.49) == 0.0 and ic_at(prof, 22.5) == ic
    assert by_index[11].catch is CatchType.IC_OFF
    assert all(ic_at(by_index[11].ic_profile(ic), t) == 0.0 for t in (0, 7, 14.9))
    normal = [pl for pl in assist if pl.catch is None]
    assert all(pl.duration_s == 15.0 and pl.ic_profile(ic) == ((0.0, ic),) for pl in normal)


def test_first_trial_of_each_condition_dropped(paper):
    _, plans = paper
    dropped = [(pl.condition, pl.index) for pl in plans if pl.dropped]
    assert dropped == [(Condition.UNCOUPLED, 1), (Condition.BASELINE, 1), (Condition.ASSIST, 1)]


def test_coupling(paper):
    _, plans = paper
    for pl in plans:
        assert pl.coupled == (pl.condition not in (Condition.PREFERRED, Condition.UNCOUPLED))


def test_calibrated_value_needed_before_assist(paper):
    _, plans = paper
    first_assist = next(pl for pl in plans if pl.condition is Condition.ASSIST)
    with pytest.raises(ValueError, match="calibrated I_c"):
        first_assist.ic_profile(None)


def test_calibration_ramp_is_monotone_and_continuous(paper):
    p, plans = paper
    block = next(b for b in p.blocks if isinstance(b, CalibrationBlock))
    ramp = calibration_ramp(block)
    assert ramp[0] == -0.02 and ramp[-1] == -0.20 and len(ramp) == 19
    cal = [pl for pl in plans if pl.condition is Condition.CALIBRATION]
    values = []
    for pl in cal:
        values += [v for _, v in pl.ic_profile(None)]
    dedup = [v for i, v in enumerate(values) if i == 0 or v != values[i - 1]]
    assert dedup == list(ramp)
    assert all(pl.task == "free_swing" for pl in cal)


def test_expected_duration(paper):
    p, plans = paper
    t = expected_duration_s(p, plans)
    assert t == pytest.approx(sum(pl.duration_s for pl in plans) + len(plans) * 23.0)


# ---- property-based: any valid assist block expands correctly -------------------------------

@st.composite
def assist_protocols(draw):
    trials = draw(st.integers(1, 20))
    numbers = draw(st.lists(st.integers(1, trials), unique=True, max_size=min(trials, 4)))
    T = draw(st.floats(5, 30))
    catch = []
    for n in numbers:
        if draw(st.booleans()):
            on = draw(st.floats(0, T))
            off = draw(st.floats(on + 0.1, on + 20))
            dur = max(T, off) + draw(st.floats(0, 10))
            catch.append({"type": "ic_off_window", "trial": n, "t_on_s": on, "t_off_s": off,
                          "duration_s": dur})
        else:
            catch.append({"type": "ic_off", "trial": n})
    n_u = draw(st.integers(1, 6))
    data = {"name": "h", "version": "1", "task": {"trial_duration_s": T},
            "blocks": [{"kind": "uncoupled", "trials": n_u},
                       {"kind": "assist", "trials": trials, "I_c": -0.1, "catch": catch}]}
    return Protocol.model_validate(data)


@settings(max_examples=60, deadline=None)
@given(assist_protocols())
def test_expansion_properties(p):
    plans = expand(p)
    assist_block = p.blocks[1]
    assert isinstance(assist_block, AssistBlock)
    assert len(plans) == 1 + p.blocks[0].trials + assist_block.trials
    assist = [pl for pl in plans if pl.condition is Condition.ASSIST]
    assert [pl.index for pl in assist] == list(range(1, assist_block.trials + 1))
    catches = {c.trial: c for c in assist_block.catch}
    for pl in assist:
        c = catches.get(pl.index)
        prof = pl.ic_profile(None)
        assert [t for t, _ in prof] == sorted(t for t, _ in prof)
        if c is None:
            assert pl.catch is None and pl.duration_s == p.task.trial_duration_s
            assert prof == ((0.0, -0.1),)
        elif c.type == "ic_off":
            assert pl.catch is CatchType.IC_OFF and all(v == 0.0 for _, v in prof)
        else:
            assert pl.duration_s == c.duration_s
            mid = (c.t_on_s + c.t_off_s) / 2
            assert ic_at(prof, mid) == 0.0 and ic_at(prof, c.t_off_s) == -0.1
            if c.t_on_s / 2 < c.t_on_s - SWITCH_TOLERANCE_S:  # a switch is due within it
                assert ic_at(prof, c.t_on_s / 2) == -0.1


@settings(max_examples=60, deadline=None)
@given(start=st.floats(-0.1, 0), step=st.floats(-0.05, -0.001), dwell=st.floats(0.5, 20),
       T=st.floats(2, 30))
def test_calibration_covers_the_whole_ramp(start, step, dwell, T):
    block = CalibrationBlock(I_c_start_kgm2=start, I_c_step_kgm2=step, dwell_s=dwell,
                             I_c_limit_kgm2=-0.2, trial_duration_s=T)
    p = Protocol(name="c", version="1", blocks=[block])
    cal = [pl for pl in expand(p) if pl.condition is Condition.CALIBRATION]
    ramp = calibration_ramp(block)
    assert all(-0.2 - 1e-9 <= v <= 0 for v in ramp)
    assert sum(pl.duration_s for pl in cal) >= len(ramp) * dwell - 1e-6
    seen = [v for pl in cal for _, v in pl.ic_profile(None)]
    assert set(ramp) <= set(seen)

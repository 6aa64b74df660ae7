"""The gait phase machine's transitions (Sec. 5.1)."""

import torch

from research.control import gait
from research.control.gait import DOUBLE, LEFT, RIGHT, SINGLE, GaitParams, GaitState, advance

P = GaitParams(swing_s=0.4, min_swing_fraction=0.5, ds_base_s=0.06, ds_per_speed_s=0.04, toe_off_s=0.1, reflex_s=0.12)
DT = 0.02


def _contacts(left, right, n=1):
    return torch.tensor([[left, right]] * n, dtype=torch.bool)


def test_double_support_lasts_linear_in_speed_then_the_trailing_leg_swings():
    for speed, expected in ((0.0, 0.06), (1.0, 0.10), (1.5, 0.12)):
        s = GaitState.initial(1, stance=torch.tensor([RIGHT]))
        ticks = 0
        while s.phase.item() == DOUBLE:
            s = advance(s, P, _contacts(True, True), torch.tensor([speed]), DT)
            ticks += 1
        assert abs(ticks * DT - expected) < DT + 1e-9
        assert s.phase.item() == SINGLE and s.stance.item() == RIGHT and s.liftoff.item()
        assert s.swing.item() == LEFT


def test_touchdown_after_min_swing_switches_stance_and_counts_a_step():
    s = GaitState(phase=torch.tensor([SINGLE]), stance=torch.tensor([RIGHT]), t_phase=torch.tensor([0.3]),
                  reflex_t=torch.zeros(1), steps=torch.zeros(1, dtype=torch.long),
                  touchdown=torch.zeros(1, dtype=torch.bool), liftoff=torch.zeros(1, dtype=torch.bool))
    s = advance(s, P, _contacts(False, True), torch.tensor([1.0]), DT)  # swing foot still up
    assert s.phase.item() == SINGLE and not s.touchdown.item()
    s = advance(s, P, _contacts(True, True), torch.tensor([1.0]), DT)
    assert s.phase.item() == DOUBLE and s.stance.item() == LEFT and s.touchdown.item() and s.steps.item() == 1
    assert s.t_phase.item() == 0.0


def test_premature_contact_triggers_the_reflex_and_keeps_swinging():
    s = GaitState(phase=torch.tensor([SINGLE]), stance=torch.tensor([LEFT]), t_phase=torch.tensor([0.12]),
                  reflex_t=torch.zeros(1), steps=torch.zeros(1, dtype=torch.long),
                  touchdown=torch.zeros(1, dtype=torch.bool), liftoff=torch.zeros(1, dtype=torch.bool))
    s = advance(s, P, _contacts(True, True), torch.tensor([1.0]), DT)  # right (swing) foot scuffs at 0.14 s
    assert s.phase.item() == SINGLE and s.stance.item() == LEFT
    assert abs(s.reflex_t.item() - P.reflex_s) < 1e-6
    s = advance(s, P, _contacts(True, False), torch.tensor([1.0]), DT)
    assert abs(s.reflex_t.item() - (P.reflex_s - DT)) < 1e-6


def test_a_contact_in_toe_off_is_the_toe_off_not_a_premature_contact():
    """The first toe_off_s of the swing is the toe-off phase: the trailing foot may still touch
    the ground; the same contact just after it starts the reflex."""
    s = GaitState.initial(1, stance=torch.tensor([RIGHT]))
    while s.phase.item() == DOUBLE:
        s = advance(s, P, _contacts(True, True), torch.tensor([0.0]), DT)
    assert not bool(GaitState.initial(1).toe_off(P)[0])  # double support is not toe-off
    in_toe_off = 0
    for _ in range(10):
        s = advance(s, P, _contacts(True, True), torch.tensor([1.0]), DT)  # the left (swing) foot still down
        assert s.phase.item() == SINGLE
        if not bool(s.toe_off(P)[0]):
            break
        assert s.reflex_t.item() == 0.0
        in_toe_off += 1
    assert abs(in_toe_off * DT - P.toe_off_s) <= DT + 1e-9
    assert abs(s.reflex_t.item() - P.reflex_s) < 1e-6  # the first contact after toe-off


def test_batch_transitions_are_independent():
    s = GaitState(phase=torch.tensor([SINGLE, SINGLE, DOUBLE]), stance=torch.tensor([RIGHT, LEFT, RIGHT]),
                  t_phase=torch.tensor([0.3, 0.3, 0.5]), reflex_t=torch.zeros(3),
                  steps=torch.zeros(3, dtype=torch.long), touchdown=torch.zeros(3, dtype=torch.bool),
                  liftoff=torch.zeros(3, dtype=torch.bool))
    contact = torch.tensor([[True, True], [True, False], [True, True]])
    s = advance(s, P, contact, torch.ones(3), DT)
    assert s.phase.tolist() == [DOUBLE, SINGLE, SINGLE]
    assert s.stance.tolist() == [LEFT, LEFT, RIGHT]
    fresh = GaitState.initial(3)
    r = gait.reset_where(s, torch.tensor([False, True, False]), fresh)
    assert r.phase.tolist() == [DOUBLE, DOUBLE, SINGLE]

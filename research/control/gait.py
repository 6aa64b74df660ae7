"""Gait phases of Sec. 5.1: swing, double support, stance and toe-off, batched over envs.

Each env is in one of two support phases, and its legs take the roles::

    SINGLE   stance leg = ``stance`` (torso stabilization, Sec. 4.1); the other leg swings
             (foot placement and swing IK, Sec. 4.2). Its first ``toe_off_s`` is the toe-off
             phase: the trailing foot is lifted along the IK trajectory, or, after a premature
             contact, by a reflexive knee-flexion torque.
    DOUBLE   both feet down after touchdown; ``stance`` is already the leading leg. Lasts
             ``ds_base_s + ds_per_speed_s * |v|``, linear in the horizontal speed ``v`` that
             the controller passes (the torso's, as in the paper, or the COM's:
             ``core.CoreParams.ds_torso_speed``), then the trailing leg becomes the swing leg.

Switching comes from the foot contact sensors and the phase clocks (the controllers'
outputs): a swing foot that touches down after ``min_swing_fraction`` of the nominal swing
ends the step; one that touches earlier is a premature contact and triggers the reflex.
All transitions are masks over the batch; no Python loop over envs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch

SINGLE, DOUBLE = 0, 1
LEFT, RIGHT = 0, 1


@dataclass(frozen=True)
class GaitParams:
    """Timing of the gait phases (s): floats, or (B,) tensors for one value per env."""

    swing_s: float = 0.32
    """Nominal swing duration at a 1 m/s command."""
    min_swing_fraction: float = 0.55
    """A touchdown before this fraction of ``swing_s`` is premature."""
    ds_base_s: float = 0.06
    """Double-support duration at zero speed."""
    ds_per_speed_s: float = 0.04
    """Added double-support time per m/s of torso speed."""
    toe_off_s: float = 0.10
    """Length of the toe-off phase at the start of swing."""
    reflex_s: float = 0.12
    """How long the reflexive knee flexion lasts after a premature contact."""


RETIRED = {"swing_per_speed_s": 0.0}
"""Retired timing parameters and their neutral values (``core.CoreParams.from_dict``): a swing
duration linear in the commanded speed (longer swings fell, paper_figures/results.md)."""


@dataclass(frozen=True)
class GaitState:
    """Per-env gait state; every field has a leading batch dimension B."""

    phase: torch.Tensor
    """(B,) long: SINGLE or DOUBLE."""
    stance: torch.Tensor
    """(B,) long: LEFT or RIGHT, the leg that carries the body (the leading one in DOUBLE)."""
    t_phase: torch.Tensor
    """(B,) time since the phase began, s."""
    reflex_t: torch.Tensor
    """(B,) time left of the reflexive knee flexion, s (0: off)."""
    steps: torch.Tensor
    """(B,) long: touchdowns so far."""
    touchdown: torch.Tensor
    """(B,) bool: a step ended at this tick (the swing leg just landed)."""
    liftoff: torch.Tensor
    """(B,) bool: a swing began at this tick."""

    @staticmethod
    def initial(batch: int, stance: torch.Tensor | None = None, device="cpu") -> "GaitState":
        """Everyone in double support; the first swing leg is the one not in ``stance`` (default right stance)."""
        z = torch.zeros(batch, device=device)
        st = torch.full((batch,), RIGHT, dtype=torch.long, device=device) if stance is None else stance.long()
        return GaitState(
            phase=torch.full((batch,), DOUBLE, dtype=torch.long, device=device), stance=st, t_phase=z.clone(),
            reflex_t=z.clone(), steps=torch.zeros(batch, dtype=torch.long, device=device),
            touchdown=torch.zeros(batch, dtype=torch.bool, device=device),
            liftoff=torch.zeros(batch, dtype=torch.bool, device=device),
        )

    @property
    def swing(self) -> torch.Tensor:
        """(B,) long: the other leg."""
        return 1 - self.stance

    def swinging(self) -> torch.Tensor:
        """(B,) bool: single support (a leg is in the air)."""
        return self.phase == SINGLE

    def toe_off(self, params: "GaitParams") -> torch.Tensor:
        """(B,) bool: the toe-off phase, the first ``toe_off_s`` of single support. The trailing
        foot leaves the ground along the swing's IK trajectory (its clearance arch starts at
        lift-off), and a contact of that foot then is the toe-off itself, not a premature one;
        a contact after it, before ``min_swing_fraction`` of the swing, starts the reflex."""
        return self.swinging() & _within_toe_off(self.t_phase, params)


def _within_toe_off(t_phase: torch.Tensor, params: GaitParams) -> torch.Tensor:
    """(B,) bool: a single-support time ``t_phase`` (s) within the toe-off phase."""
    return t_phase <= params.toe_off_s


def double_support_duration(params: GaitParams, speed: torch.Tensor) -> torch.Tensor:
    """(B,) double-support time (s), linear in the horizontal speed (m/s) the controller passes."""
    return params.ds_base_s + params.ds_per_speed_s * speed.abs()


def advance(state: GaitState, params: GaitParams, contact: torch.Tensor, speed: torch.Tensor, dt: float) -> GaitState:
    """One control tick of the phase machine.

    Args:
        contact: (B, 2) bool, left and right sole in contact.
        speed: (B,) horizontal speed that sets the double support (torso or COM), m/s.
        dt: control period, s.
    """
    t = state.t_phase + dt
    swing_contact = contact.gather(1, state.swing[:, None])[:, 0]
    single = state.phase == SINGLE
    late_enough = t >= params.min_swing_fraction * params.swing_s
    touchdown = single & swing_contact & late_enough
    premature = single & swing_contact & ~late_enough & ~_within_toe_off(t, params)
    ds_over = (state.phase == DOUBLE) & (t >= double_support_duration(params, speed))

    # Touchdown: the swing leg becomes the (leading) stance leg, double support begins.
    stance = torch.where(touchdown, state.swing, state.stance)
    phase = torch.where(touchdown, DOUBLE, torch.where(ds_over, SINGLE, state.phase))
    t = torch.where(touchdown | ds_over, torch.zeros_like(t), t)
    reflex_on = (params.reflex_s * torch.ones_like(t)).to(t.dtype)
    reflex = torch.where(premature, reflex_on, (state.reflex_t - dt).clamp(min=0.0))
    reflex = torch.where(touchdown | ds_over, torch.zeros_like(reflex), reflex)
    return replace(state, phase=phase, stance=stance, t_phase=t, reflex_t=reflex,
                   steps=state.steps + touchdown.long(), touchdown=touchdown, liftoff=ds_over)


def reset_where(state: GaitState, mask: torch.Tensor, fresh: GaitState) -> GaitState:
    """Replace the envs in ``mask`` (B,) bool by ``fresh`` (after an env reset)."""
    pick = lambda a, b: torch.where(mask, b, a)  # noqa: E731
    return GaitState(**{f: pick(getattr(state, f), getattr(fresh, f)) for f in state.__dataclass_fields__})

"""Speed regulation of the core (issue 29): what lets the core walk faster than about 1 m/s.

The paper's core regulates speed only through Eq. 17's foot placement, and without these terms
the core walks about 0.96 m/s whatever the command from 1.0 m/s up (the stance knee's extension
is the gait's only energy source; the ankle rests at its stop). Six terms, each off at its
neutral value (``SpeedParams``' defaults; on in the committed ``params/core_1.8m.json`` since
2026-12-21 but for the lag force and the integral), read a reference speed ``v_ref`` that ramps towards the
command (its lead over the body's speed on since 2026-12-24):

* **Reference** (the start): ``v_ref`` begins at the forward COM speed measured at the first
  tick (the launch, ``commands.LAUNCH_SPEED_MPS``, clamped to [0, command]) and moves
  towards the command by at most ``ramp_mps2 * dt`` per tick (a rate limit, not a time gate:
  a command that changes mid-trial is followed the same way). ``ramp_mps2`` 0: ``v_ref`` is
  the command. With ``lead_mps`` > 0 it is also held at most that far above v_avg, the forward
  COM speed low-passed over ``lag_filter_s``: ``v_ref = min(ramped, v_avg + lead)``, so the
  reference ramps from the body's own speed where the body lags the time ramp. In the launch
  into 1.3 m/s, where the core without it fell in 4 of 140 trials (5-7 s), a 0.2 m/s lead
  fell in none of 110 (paper_figures/results.md, speed regulation).
* **Virtual force** on the body at the stance hip (velocity tuning, Coros, Beaudoin & van de
  Panne 2010, "Generalized biped walking control", Sec. 4.3; Pratt et al. 2001, "Virtual
  model control", the Jacobian-transpose map). Along the walking heading h (world, unit,
  horizontal)::

      F = clip(k(v_ref) (v_ref - v_fwd), -F_max, F_max) h                       (N, world)
      k(v) = k0 clamp((v - v_k0) / (v_k1 - v_k0), floor, 1)                     (N s/m)
      tau_j = J_hip,j^T F_t,  J_hip,j = d x_hip / d q_j = -a_j x (x_hip - p_j)   (foot fixed)

  with v_fwd the COM's forward speed (m/s), F_t = R^T F the force in the torso frame, and
  a_j, p_j, x_hip the stance leg's joint axes, joint points and hip (hip-z joint point),
  torso frame, m. Only the stance knee, ankle-y and ankle-x get these torques (N m); the
  hip torques stay the torso stabiliser's (Eqs. 9-14), Pratt's split of a virtual force
  between the leg and the body. In single support only (in double support the trailing
  leg's load would be unknown).
* **Lag force** (one-sided velocity tuning): added to F's magnitude before its clip,
  ``k_lag max(v_ref - max(v_fwd, v_avg) - d, 0)`` (N), with v_avg the forward COM speed
  low-passed over ``lag_filter_s`` and d ``lag_deadband_mps``. It pushes only when the body
  has lagged its reference by more than d both now and over the filter's time, at every
  speed: the launch's own acceleration (the body ahead of the filter) and a step's trough
  (the filter ahead of the body) hold it off. A load the controller does not model (a
  backpack) keeps the launch in a crouch behind the stance foot, and this is what carried it;
  it costs sagittal push recoveries (paper_figures/results.md, payload). Off in the
  committed file.
* **Integral** (a PI speed loop): the force's error read as ``v_ref + I - v_fwd``, with
  ``dI/dt = k_i (v_ref - v_avg)`` while the reference has reached the command above
  ``fast_from_mps`` (0 in the launch and at the slower gaits), I within [0,
  ``integral_max_mps``]. The proportional force alone leaves the body 0.09 m/s short at
  1.3 m/s. With ``integral_schedule_fraction`` s_I > 0 the cadence, hip-damping and lean
  schedules below read ``v_ref + s_I I`` instead of ``v_ref``: the loop then moves the gait
  itself (a shorter swing, more lean) where the body lags, as a PI loop on the gait's speed
  parameter does, instead of only pushing harder through a gait set for the command.
  Off in the committed file (paper_figures/results.md, speed regulation).
* **Cadence from the command**: the nominal swing (Sec. 5.1) shortened by
  ``clamp(c (v_ref - v_fast0), 0, max_swing_shortening_s)`` (s; c in s per m/s), i.e. only
  above ``fast_from_mps``, where the faster body must step sooner.
* **Above ``fast_from_mps``** a blend ``b = clamp((v_ref - v_fast0) / (v_fast1 - v_fast0), 0, 1)``
  (0 at and below ``fast_from_mps``, 1 from ``fast_full_mps``):

  - the stance hip-y damping (``CoreParams.stance_hip_kd``, on the leg-torso joint rate)
    scaled by ``1 - b (1 - fast_hip_y_kd_scale)``: on the joint rate it drags the torso
    forward as the stance leg rotates over the foot, which pitches the torso at speed;
    hip-x keeps the full damping (without it seeds fall);
  - Eq. 9's torso angle reference leaned forward by ``b^n fast_torso_lean_rad`` (rad, n
    ``fast_torso_lean_power``): the lean that the hip-y damping gave by dragging, now explicit
    and steady. With n = 1 the full lean's fraction at 1.15-1.2 m/s, where the body is slower
    than at 1.3, pitched it into a fall (3-4 of 10 seeds in 20 s); n = 2 keeps the lean of
    1.3 m/s and walks 1.05-1.3 m/s (results.md, speed regulation).

Measured against the committed core: paper_figures/results.md (corrections to the paper's
structure, speed regulation).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch

from research.envs.mjcf import JOINTS

LEG_JOINTS = len(JOINTS)
HIP_Z, KNEE, ANKLE_Y, ANKLE_X = ([j.name for j in JOINTS].index(n) for n in ("hip_z", "knee", "ankle_y", "ankle_x"))
"""Indices within a leg's joints (``mjcf.JOINTS`` order)."""


@dataclass(frozen=True)
class SpeedParams:
    """Speed regulation (module docstring); each term off at its default. Floats, or (B,)
    tensors for one value per env (``core._per_env_params``)."""

    ramp_mps2: float = 0.0
    """Rate at which the reference speed moves towards the command (m/s^2); 0: the reference
    is the command."""
    lead_mps: float = 0.0
    """The reference at most this far above the low-passed forward speed v_avg (m/s; the
    filter of ``lag_filter_s``): a reference that ramps from the body's own speed, so that a
    body slower than the time ramp is not asked for more; 0: off."""
    force_gain_n_s_per_m: float = 0.0
    """k0: virtual force per m/s of speed error (N s/m); 0: no virtual force."""
    force_max_n: float = 250.0
    """F_max: clip of the virtual force (N)."""
    force_gain_floor: float = 0.3
    """The gain's fraction at references at and below ``force_gain_from_mps``."""
    force_gain_from_mps: float = 0.7
    """v_k0: the gain is at its floor at and below this reference (m/s)."""
    force_gain_full_mps: float = 1.0
    """v_k1: the gain is k0 from this reference up (m/s)."""
    lag_gain_n_s_per_m: float = 0.0
    """k_lag: forward force per m/s of lag beyond the deadband (N s/m); 0: no lag force."""
    lag_deadband_mps: float = 0.1
    """d: the lag (the reference minus the larger of the speed and its low-passed value, m/s) below
    which the lag force is zero."""
    lag_filter_s: float = 0.3
    """Time constant of the low-passed forward speed v_avg (s)."""
    integral_gain_per_s: float = 0.0
    """k_i: integral action on the speed error (1/s): the force aims at ``v_ref + I`` with
    dI/dt = k_i (v_ref - v_avg) while the reference has reached the command above
    ``fast_from_mps`` (I = 0 elsewhere), I within [0, ``integral_max_mps``]; 0: off."""
    integral_max_mps: float = 0.1
    """Bound on the integral's speed offset I (m/s)."""
    integral_schedule_fraction: float = 0.0
    """s_I: the cadence, hip-damping and lean schedules read ``v_ref + s_I I`` (the integral also
    moves the gait, not only the force's target); 0: they read ``v_ref`` (off)."""
    fast_from_mps: float = 1.0
    """v_fast0: the cadence, hip-damping and lean terms start above this reference (m/s)."""
    fast_full_mps: float = 1.3
    """v_fast1: the hip-damping and lean terms are at full strength from this reference (m/s)."""
    swing_shortening_s_per_mps: float = 0.0
    """c: the swing is shorter by this per m/s of reference above ``fast_from_mps`` (s s/m); 0: off."""
    max_swing_shortening_s: float = 0.1
    """Bound on that shortening (s)."""
    fast_hip_y_kd_scale: float = 1.0
    """The stance hip-y damping's fraction at full blend (1: unchanged, off; 0: none)."""
    fast_torso_lean_rad: float = 0.0
    """Eq. 9's forward torso lean at full blend (rad); 0: off."""
    fast_torso_lean_power: float = 1.0
    """n: the lean grows as b^n with the blend (1: linear)."""

    def terms(self) -> dict[str, bool]:
        """Which terms act in any env (the parameters are fixed): force, lag, lead, integral, cadence,
        hip_y, lean."""
        on = lambda name, neutral: bool(torch.as_tensor(getattr(self, name) != neutral).any())  # noqa: E731
        return {"force": on("force_gain_n_s_per_m", 0.0), "lag": on("lag_gain_n_s_per_m", 0.0),
                "lead": on("lead_mps", 0.0), "integral": on("integral_gain_per_s", 0.0),
                "cadence": on("swing_shortening_s_per_mps", 0.0), "hip_y": on("fast_hip_y_kd_scale", 1.0),
                "lean": on("fast_torso_lean_rad", 0.0)}


FLOAT_FIELDS = tuple(f.name for f in fields(SpeedParams))


def launch_reference(forward_speed: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
    """(B,) the reference at the first tick: the measured forward COM speed ``forward_speed``
    (B,) m/s within [0, ``command`` (B,) m/s]."""
    return torch.minimum(forward_speed.clamp(min=0.0), command)


def reference(previous: torch.Tensor | None, command: torch.Tensor, p: SpeedParams, dt: float) -> torch.Tensor:
    """(B,) this tick's reference speed (m/s): ``previous`` (B,) moved towards ``command`` (B,)
    by at most ``ramp_mps2 * dt``; the command where ``ramp_mps2`` is 0 or there is no
    previous reference (a state from before the field existed)."""
    if previous is None:
        return command
    step = torch.as_tensor(p.ramp_mps2, dtype=command.dtype) * dt
    ramped = previous + (command - previous).clamp(-step, step)
    return torch.where(step > 0, ramped, command)


def led_reference(v_ref: torch.Tensor, v_avg: torch.Tensor, p: SpeedParams) -> torch.Tensor:
    """(B,) ``v_ref`` (B,) at most ``lead_mps`` above the low-passed forward speed ``v_avg`` (B,)
    and never below 0 (m/s); ``v_ref`` where ``lead_mps`` is 0."""
    lead = torch.as_tensor(p.lead_mps, dtype=v_ref.dtype)
    led = torch.minimum(v_ref, (v_avg + lead).clamp(min=0.0))
    return torch.where(lead > 0, led, v_ref)


def _ramp(v: torch.Tensor, lo, hi, floor=0.0) -> torch.Tensor:
    """(B,) clamp((v - lo) / (hi - lo), floor, 1); the bounds floats or (B,) tensors."""
    x = (v - lo) / (hi - lo)
    return torch.minimum(torch.maximum(x, torch.as_tensor(floor, dtype=x.dtype)), torch.ones_like(x))


def fast_blend(v_ref: torch.Tensor, p: SpeedParams) -> torch.Tensor:
    """(B,) b of the module docstring: 0 at and below ``fast_from_mps``, 1 from ``fast_full_mps``."""
    return _ramp(v_ref, p.fast_from_mps, p.fast_full_mps)


def force_gain(v_ref: torch.Tensor, p: SpeedParams) -> torch.Tensor:
    """(B,) k(v_ref) (N s/m): k0 at and above ``force_gain_full_mps``, its floor fraction at and
    below ``force_gain_from_mps``, linear between."""
    return p.force_gain_n_s_per_m * _ramp(v_ref, p.force_gain_from_mps, p.force_gain_full_mps, p.force_gain_floor)


def filtered_speed(previous: torch.Tensor | None, v_fwd: torch.Tensor, p: SpeedParams, dt: float) -> torch.Tensor:
    """(B,) v_avg this tick: ``previous`` (B,) moved towards the forward COM speed ``v_fwd``
    (B,) m/s by dt / ``lag_filter_s`` of the gap (first order); ``v_fwd`` where there is no
    previous value (a state from before the field existed)."""
    if previous is None:
        return v_fwd
    alpha = torch.clamp(dt / torch.as_tensor(p.lag_filter_s, dtype=v_fwd.dtype), max=1.0)
    return previous + alpha * (v_fwd - previous)


def integral(previous: torch.Tensor | None, v_ref: torch.Tensor, command: torch.Tensor, v_avg: torch.Tensor,
             p: SpeedParams, dt: float) -> torch.Tensor:
    """(B,) the integral's speed offset I this tick (m/s): ``previous`` (B,) plus k_i (v_ref -
    v_avg) dt, within [0, ``integral_max_mps``], where the reference ``v_ref`` (B,) has reached
    the ``command`` (B,) above ``fast_from_mps``; 0 elsewhere (the launch, the slower gaits).
    The regulator's proportional force leaves a steady error (the core walks 1.3 m/s at about
    1.21); the integral removes it, as a PI speed loop does."""
    prev = torch.zeros_like(v_ref) if previous is None else previous
    on = (v_ref >= command - 1e-6) & (v_ref > p.fast_from_mps)
    grown = (prev + p.integral_gain_per_s * (v_ref - v_avg) * dt).clamp(min=0.0)
    grown = torch.minimum(grown, torch.as_tensor(p.integral_max_mps, dtype=grown.dtype))
    return torch.where(on, grown, torch.zeros_like(grown))


def schedule_reference(v_ref: torch.Tensor, offset: torch.Tensor | None, p: SpeedParams) -> torch.Tensor:
    """(B,) the reference that the cadence, hip-damping and lean schedules read (m/s):
    ``v_ref`` (B,) plus ``integral_schedule_fraction`` times the integral's ``offset`` I (B,);
    ``v_ref`` itself where there is no integral (None)."""
    if offset is None:
        return v_ref
    return v_ref + p.integral_schedule_fraction * offset


def forward_force(v_ref: torch.Tensor, v_fwd: torch.Tensor, p: SpeedParams,
                  v_avg: torch.Tensor | None = None, offset: torch.Tensor | None = None) -> torch.Tensor:
    """(B,) the virtual force along the heading (N): clip(k(v_ref) (v_ref + I - v_fwd) + lag, +-F_max),
    lag = k_lag max(v_ref - max(v_fwd, v_avg) - d, 0) where ``v_avg`` (B,) is given (the lag term on),
    I the integral's ``offset`` (B,) where given."""
    f = force_gain(v_ref, p) * (v_ref - v_fwd if offset is None else v_ref + offset - v_fwd)
    if v_avg is not None:  # the lag: the smaller of the instantaneous and the low-passed one
        f = f + p.lag_gain_n_s_per_m * (v_ref - torch.maximum(v_fwd, v_avg) - p.lag_deadband_mps).clamp(min=0.0)
    return torch.maximum(torch.minimum(f, torch.as_tensor(p.force_max_n, dtype=f.dtype)),
                         -torch.as_tensor(p.force_max_n, dtype=f.dtype))


def hip_jacobian(kin, stance: torch.Tensor) -> torch.Tensor:
    """(B, 6, 3) d x_hip / d q_j of the stance leg's joints with its foot fixed, torso frame
    (m/rad): -a_j x (x_hip - p_j), ``kin`` the measured pose's ``KinematicsOutput``, ``stance``
    (B,) 0 left / 1 right. The hip point is the hip-z joint's (the leg's first joint)."""
    rows = torch.arange(stance.shape[0])[:, None]
    idx = stance[:, None].long() * LEG_JOINTS + torch.arange(LEG_JOINTS)[None]
    p, a = kin.joint_pos[rows, idx], kin.joint_axis[rows, idx]  # (B, 6, 3)
    return -torch.linalg.cross(a, p[:, HIP_Z:HIP_Z + 1] - p, dim=-1)


def virtual_force_torques(kin, R: torch.Tensor, stance: torch.Tensor, force_world: torch.Tensor) -> torch.Tensor:
    """(B, 6) stance-leg joint torques (N m) that push the hip with ``force_world`` (B, 3) N
    (world), the foot fixed: J_hip^T R^T F on the knee, ankle-y and ankle-x, zero on the hips.
    ``R`` (B, 3, 3) torso-to-world."""
    force_torso = (R.transpose(1, 2) @ force_world[..., None])[..., 0]
    tau = (hip_jacobian(kin, stance) * force_torso[:, None, :]).sum(-1)
    leg_only = torch.zeros(LEG_JOINTS, dtype=tau.dtype)
    leg_only[[KNEE, ANKLE_Y, ANKLE_X]] = 1.0
    return tau * leg_only


def forward_speed(com_vel: torch.Tensor, cy: torch.Tensor, sy: torch.Tensor) -> torch.Tensor:
    """(B,) the COM's speed along the heading (m/s): ``com_vel`` (B, 3) world, ``cy``, ``sy`` (B,)."""
    return cy * com_vel[:, 0] + sy * com_vel[:, 1]


def stance_force_torques(kin, R, stance, single, v_ref, com_vel, cy, sy, p: SpeedParams, v_avg=None, offset=None):
    """(B, 6) the stance leg's virtual-force torques (N m) and (B,) the force along the heading
    (N): ``single`` (B,) bool single support (zero elsewhere), ``com_vel`` (B, 3) world m/s,
    ``cy``, ``sy`` (B,) the heading's cosine and sine, ``v_avg`` (B,) the low-passed forward
    speed (None: no lag term), ``offset`` (B,) the integral's I (None: no integral)."""
    v_fwd = forward_speed(com_vel, cy, sy)
    f = forward_force(v_ref, v_fwd, p, v_avg, offset) * single.to(v_ref.dtype)
    force_world = torch.stack([cy * f, sy * f, torch.zeros_like(f)], -1)
    return virtual_force_torques(kin, R, stance, force_world), f


def swing_shortening(v_ref: torch.Tensor, p: SpeedParams) -> torch.Tensor:
    """(B,) s by which the nominal swing shortens: clamp(c (v_ref - v_fast0), 0, max)."""
    s = p.swing_shortening_s_per_mps * (v_ref - p.fast_from_mps)
    return torch.minimum(s.clamp(min=0.0), torch.as_tensor(p.max_swing_shortening_s, dtype=s.dtype))


def stance_hip_y_kd(kd, v_ref: torch.Tensor, p: SpeedParams) -> torch.Tensor:
    """(B,) the stance hip-y damping (N m s/rad): ``kd`` scaled by 1 - b (1 - fast_hip_y_kd_scale)."""
    return kd * (1.0 - fast_blend(v_ref, p) * (1.0 - p.fast_hip_y_kd_scale))


def torso_lean(v_ref: torch.Tensor, p: SpeedParams) -> torch.Tensor:
    """(B,) Eq. 9's added forward lean (rad): b^n fast_torso_lean_rad."""
    return fast_blend(v_ref, p) ** p.fast_torso_lean_power * p.fast_torso_lean_rad

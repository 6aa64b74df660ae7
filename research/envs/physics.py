"""Physics backend: N MuJoCo simulations stepped together in C, on all cores.

Why this and not TorchRL's ``MujocoEnv``: its C-MuJoCo backend simulates one env, so a
batch would go through ``SerialEnv``/``ParallelEnv`` (one Python step or one process per
env), which on a 2-core machine costs more than the physics. Here the whole batch is one
array of MuJoCo states, ``(N, nstate)``, advanced by ``mujoco.rollout`` with a persistent
thread pool: no Python per env or per substep on the hot path. The env (``exo_env.py``)
talks only to the small interface below (``step``, ``set_state``, ``qpos``, ``qvel``,
``sensor``), so a GPU backend (mujoco-torch, MJX) can replace this class behind the same
env API.

Statures may be mixed: each env has its own ``MjModel``; all share one size signature.
Commands are held constant across the substeps of a control period (zero-order hold); the
PD loops inside MuJoCo still run at every physics step.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np
from mujoco import rollout

from research.envs.mjcf import load_model

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
CONTROL_SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED

MAX_SPEED = 50.0
"""Any generalized velocity above this (m/s or rad/s) is a numerical blow-up."""
MAX_ACCEL = 5e4
"""Any generalized acceleration above this (m/s^2 or rad/s^2), measured across one physics
step, is a numerical blow-up (a 1000 N push on the 50 kg torso is 20 m/s^2; foot impacts
reach a few thousand)."""


FEET_AT_REST_DAMPING = 0.02
"""Damping of the least-squares launch velocities (``BatchedMujoco.feet_at_rest``), m."""


@lru_cache(maxsize=32)
def cached_model(height_m: float, payload_kg: float = 0.0) -> mujoco.MjModel:
    """One compiled model per stature and payload, shared by every env of that stature (read-only use)."""
    return load_model(height_m, payload_kg)


@dataclass(frozen=True)
class StepResult:
    """What one control period produced, per env.

    unstable: (N,) bool; NaN/Inf, MuJoCo's own reset after a bad acceleration, or
        velocities/accelerations past MAX_SPEED/MAX_ACCEL at any substep.
    """

    unstable: np.ndarray


class BatchedMujoco:
    """N MuJoCo simulations held as one state array.

    Args:
        heights_m: (N,) statures (m).
        substeps: physics steps per control step.
        threads: worker threads for ``mujoco.rollout``.
        payload_kg: mass added to the backpack (kg, ``mjcf.build_mjcf``): one for every env, or
            (N,) one per env.
    """

    def __init__(self, heights_m, substeps: int, threads: int = 2, payload_kg=0.0):
        self.heights = np.asarray(heights_m, dtype=np.float64).reshape(-1)
        payloads = np.broadcast_to(np.asarray(payload_kg, dtype=np.float64), self.heights.shape)
        self.models = [cached_model(float(h), float(m)) for h, m in zip(self.heights, payloads)]
        m = self.models[0]
        self.num_envs, self.substeps, self.threads = len(self.models), int(substeps), int(threads)
        self.nq, self.nv, self.nu, self.nbody = m.nq, m.nv, m.nu, m.nbody
        self.nstate = mujoco.mj_stateSize(m, STATE_SPEC)
        self.ncontrol = mujoco.mj_stateSize(m, CONTROL_SPEC)
        self._qpos0 = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME)
        self._qvel0 = self._qpos0 + self.nq
        self.torso_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso")
        self._xfrc0 = self.nu + 6 * self.torso_id
        self.sensor_slices = {
            m.sensor(i).name: slice(m.sensor_adr[i], m.sensor_adr[i] + m.sensor_dim[i]) for i in range(m.nsensor)
        }
        self._thread_data = [mujoco.MjData(m) for _ in range(self.threads)]
        self._scratch = {id(model): mujoco.MjData(model) for model in self.models}
        self._rollout = rollout.Rollout(nthread=self.threads)
        self.state = np.zeros((self.num_envs, self.nstate))
        self.sensordata = np.zeros((self.num_envs, m.nsensordata))
        self._control = np.zeros((self.num_envs, self.substeps, self.ncontrol))
        self._state_out = np.zeros((self.num_envs, self.substeps, self.nstate))
        self._sensor_out = np.zeros((self.num_envs, self.substeps, m.nsensordata))
        self.timestep = float(m.opt.timestep)
        self._leg_touch_cols = self.sensor_slices["leg_touch"]
        self.leg_touch = np.zeros(self.num_envs, bool)
        """(N,) bool: a geom of one leg touched one of the other at some substep of the last
        period (False after a reset)."""

    def close(self) -> None:
        self._rollout.close()

    # ---- state accessors (views into the batch state) -------------------------------------
    @property
    def qpos(self) -> np.ndarray:
        """(N, nq): torso position (3, world), quaternion (4, w first), 12 joint angles (rad)."""
        return self.state[:, self._qpos0 : self._qpos0 + self.nq]

    @property
    def qvel(self) -> np.ndarray:
        """(N, nv): torso linear velocity (3, world), angular velocity (3, torso frame), 12 joint rates."""
        return self.state[:, self._qvel0 : self._qvel0 + self.nv]

    @property
    def time(self) -> np.ndarray:
        """(N,) simulated time since each env's last reset (s)."""
        return self.state[:, 0]

    def sensor(self, name: str) -> np.ndarray:
        """(N, dim) the named sensor at the end of the last control period."""
        return self.sensordata[:, self.sensor_slices[name]]

    # ---- stepping --------------------------------------------------------------------------
    def step(self, ctrl: np.ndarray, torso_force: np.ndarray) -> StepResult:
        """Advance every env by one control period.

        Args:
            ctrl: (N, nu) actuator controls, held for the period.
            torso_force: (N, 3) world-frame force (N) at the torso's centre of mass, held for
                the period (the torso body's COM is the geometric centre: Table 1 offset 0).
        """
        self._control[:, :, : self.nu] = ctrl[:, None, :]
        self._control[:, :, self._xfrc0 : self._xfrc0 + 3] = torso_force[:, None, :]
        start_time = self.state[:, 0].copy()
        start_qvel = self.qvel.copy()
        self._rollout.rollout(
            self.models,
            self._thread_data,
            self.state,
            self._control,
            control_spec=CONTROL_SPEC,
            skip_checks=True,
            nstep=self.substeps,
            state=self._state_out,
            sensordata=self._sensor_out,
        )
        unstable = self._unstable(start_time, start_qvel)
        self.state[:] = self._state_out[:, -1]
        self.sensordata[:] = self._sensor_out[:, -1]
        self.leg_touch = self._sensor_out[:, :, self._leg_touch_cols].max(axis=(1, 2)) > 0
        return StepResult(unstable=unstable)

    def _unstable(self, start_time: np.ndarray, start_qvel: np.ndarray) -> np.ndarray:
        """(N,) bool: a blow-up anywhere in the period just simulated.

        MuJoCo itself resets a simulation whose state turns NaN or huge (its mj_check*
        functions), so a blow-up shows as a jump back in time; anything that slips through shows
        as a non-finite final state or a velocity or acceleration out of bounds at some substep.
        """
        traj = self._state_out
        qvel = traj[:, :, self._qvel0 : self._qvel0 + self.nv]
        with np.errstate(invalid="ignore"):
            finite = np.isfinite(traj[:, -1].sum(axis=1) + self._sensor_out[:, -1].sum(axis=1))
            dv = np.abs(np.diff(qvel, axis=1, prepend=start_qvel[:, None])).max(axis=(1, 2))
            bad = (np.abs(qvel).max(axis=(1, 2)) > MAX_SPEED) | (dv > MAX_ACCEL * self.timestep)
        time_jump = np.abs(traj[:, -1, 0] - start_time - self.substeps * self.timestep) > 1e-9
        return ~finite | bad | time_jump

    # ---- resets -----------------------------------------------------------------------------
    def set_state(self, env_ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Put envs ``env_ids`` at (qpos, qvel) with time 0 and refresh their sensors.

        A loop over the envs being reset (rare, not per step): MuJoCo needs one forward pass each
        to compute the sensors of the new state.
        """
        for k, i in enumerate(np.asarray(env_ids).reshape(-1)):
            model = self.models[i]
            data = self._scratch[id(model)]
            mujoco.mj_resetData(model, data)
            data.qpos[:], data.qvel[:] = qpos[k], qvel[k]
            mujoco.mj_forward(model, data)
            mujoco.mj_getState(model, data, self.state[i], STATE_SPEC)
            self.sensordata[i] = data.sensordata
            self.leg_touch[i] = False

    def feet_at_rest(self, env_ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """``qvel`` with each leg's joint velocities replaced so that both feet stand still.

        For a torso moving at the free joint's velocity, each leg's six joint rates solve
        J_leg qd_leg = -J_free qvel_free, J the 6-row (sole site, foot rotation) Jacobian: the
        launch of a walk with the body in motion and the feet planted, not sliding.
        """
        out = np.array(qvel, dtype=float, copy=True)
        for k, i in enumerate(np.asarray(env_ids).reshape(-1)):
            model = self.models[i]
            data = self._scratch[id(model)]
            mujoco.mj_resetData(model, data)
            data.qpos[:] = qpos[k]
            mujoco.mj_forward(model, data)
            for leg, side in enumerate(("left", "right")):
                jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
                mujoco.mj_jacSite(model, data, jp, jr, model.site(f"{side}_sole").id)
                jac = np.vstack([jp, jr])
                cols = slice(6 + 6 * leg, 12 + 6 * leg)
                # Damped least squares: a straight knee makes the leg's Jacobian singular (the
                # rates along the lost direction would blow up); the feet keep a residual
                # velocity of a few mm/s at most.
                a, b = jac[:, cols], -jac[:, :6] @ out[k, :6]
                out[k, cols] = a.T @ np.linalg.solve(a @ a.T + FEET_AT_REST_DAMPING**2 * np.eye(6), b)
        return out

    def default_qpos(self) -> np.ndarray:
        """(N, nq) every env's model standing with joints at zero (its qpos0)."""
        return np.stack([m.qpos0 for m in self.models])

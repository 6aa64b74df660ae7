"""The settings of a training run, as frozen dataclasses: ``TrainConfig`` with the exo env's
``EnvConfig`` and the PPO settings ``PPOConfig`` nested in it, the residuals' bounds, and the
one ``validate`` that every rule of a run request goes through.

Stdlib only (torch is imported inside the two methods that build tensors), so that
``research train`` builds its flags from these fields (``research.configs.add_flags``) and
refuses a bad request before it imports torch. The PPO presets' reading of the paper's Table 2
is in ``research.algos.ppo``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

from research.configs import ConfigError, field_flag, from_dict
from research.envs.body import NOMINAL_HEIGHT_M, HeightOutOfRangeError, check_height
from research.envs.commands import LAUNCH_SPEED_MPS
from research.envs.config import EnvConfig
from research.envs.rewards import REWARD_PRESETS

METHODS = ("global", "local")
ACTION_SPACES = ("paper", "extended", "push-off", "sagittal", "planar", "step-length", "step-length-push-off",
                 "step-length-cadence", "step-length-capped", "step-length-tapered",
                 "step-length-scheduled",
                 "planar-outward", "planar-outward-held")
"""The residual's action spaces (``ResidualBounds``: the paper's, and its named variants)."""
CORE_CONTROLLERS = ("core-clipped", "raw-core")
"""The cores a residual trains on (``control.core.CONTROLLERS``)."""
ACTION_SIZE = 6
"""The paper's action space: foot placement (x, y, z) and stance joint velocities (hip-y,
hip-x, knee). The extended one (``ResidualBounds.extended``) adds the swing duration and
the stance ankle's torque: 8."""
STEER_RATE_RAD_S = 0.5
"""``control.steering.MAX_TURN_RATE_RAD_S``: the steering rate a bare ``steer`` of old runs meant."""


@dataclass(frozen=True)
class PPOConfig:
    """PPO settings (see the module docstring for the presets' reading of Table 2)."""

    num_envs: int = 256
    """Envs collected in parallel (one batched env)."""
    steps_per_env: int = 20
    """Control steps per env per iteration; an iteration collects num_envs x steps_per_env."""
    minibatch_size: int = 512
    """Samples per minibatch (Table 2)."""
    minibatches_per_iteration: int = 100
    """Minibatch updates per iteration (Table 2; 10 epochs of the paper preset's 5,120 samples)."""
    actor_lr: float = 1e-5
    """Adam learning rate of the actor (Table 2)."""
    critic_lr: float = 1e-4
    """Adam learning rate of the critic (Table 2)."""
    gamma: float = 0.995
    """Discount (Table 2)."""
    lmbda: float = 0.95
    """GAE lambda (Table 2)."""
    clip_epsilon: float = 0.2
    """Clipped-surrogate epsilon (Table 2)."""
    entropy_coeff: float = 0.0
    """Entropy bonus weight (none in the paper)."""
    critic_loss: str = field(default="l1", metadata={"choices": ("l1", "l2", "smooth_l1")})
    """``l1``, ``l2`` or ``smooth_l1``."""
    critic_coeff: float = 1.0
    """Value-loss weight."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip, applied to each network separately."""
    hidden: tuple[int, ...] = (400, 400, 400)
    """Hidden layer widths of actor and critic (Table 2: 3 x 400)."""
    activation: str = field(default="leaky_relu", metadata={"choices": ("leaky_relu", "tanh", "relu")})
    """Hidden activation (Table 2: Leaky ReLU)."""
    init_std: float = 0.1
    """Initial standard deviation of the Gaussian actor (action units)."""
    bf16_update: bool = field(default=False, metadata={"show": "on where the CPU has bfloat16 hardware"})
    """Run the update's forward and backward passes of both networks under CPU autocast to
    bfloat16 (the matrix products on the CPU's AVX512-BF16 or AMX units); the weights, the
    gradients' accumulation, Adam and the losses stay float32 (``networks._float32_output``).
    Collection and GAE are float32 either way. Not given, ``resolve`` turns it on where the CPU
    multiplies bfloat16 in hardware (``bf16_matmul_supported``: three training seeds learned as
    in float32, in half the update's time; results.md, training throughput) and off elsewhere
    (emulated, it is many times slower); a run records the setting it took in its config.json.
    The committed policies were trained in float32. ``research train --bf16-update`` /
    ``--no-bf16-update`` to choose."""

    @property
    def frames_per_iteration(self) -> int:
        return self.num_envs * self.steps_per_env

    def to_dict(self) -> dict:
        return asdict(self)


PRESETS = {
    "paper": PPOConfig(),
    "paper_fast_actor": PPOConfig(actor_lr=1e-4),
    "gym_mujoco": PPOConfig(num_envs=1, steps_per_env=2048, minibatch_size=64, minibatches_per_iteration=320,
                            actor_lr=3e-4, critic_lr=3e-4, gamma=0.99, critic_loss="l2", critic_coeff=0.5,
                            max_grad_norm=0.5, hidden=(64, 64), activation="tanh", init_std=1.0),
}


def preset(name: str, **overrides) -> PPOConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown PPO preset {name!r}; choose one of {', '.join(PRESETS)}")
    return replace(PRESETS[name], **overrides)


@dataclass(frozen=True)
class ResidualBounds:
    """Largest residual per component; the policy's action in [-1, 1] scales to these."""

    foot_m: tuple[float, float, float] = (0.15, 0.10, 0.05)
    """Swing-foot target residual, forward / left / up (m). The core's own forward target sits
    at the COM; 0.15 m lets a policy place the foot as far ahead as a 300 N push needs
    (0.32-0.36 m from Eq. 17 at full leg reach, see paper_figures/results.md)."""
    stance_qd_rad_s: tuple[float, float, float] = (1.0, 1.0, 0.5)
    """Stance hip-y, hip-x and knee velocity targets (rad/s): with the committed damping
    (hip 43 N m s/rad, knee 75) at most about 43 N m at the hips and 38 N m at the knee."""

    swing_s: float = 0.0
    """Swing-duration residual (s), every tick; > 0 (with ``stance_ankle_nm``) makes the
    action space the extended one (8 components)."""
    stance_ankle_nm: float = 0.0
    """Stance ankle-y torque residual (N m), every tick (the extended action space)."""
    foot_filter_s: float = 0.0
    """> 0: the swing foot's residual (its three components) passes a first-order low-pass filter
    of this time constant (s) before it moves the target, as legged robots' policies have their
    actions smoothed: the core's 1.3 m/s gait falls under a foot target that moves +-3 cm from
    tick to tick (5 of 10) and walks under +-0.75 cm (paper_figures/results.md, "core-dither").
    0: the paper's, the action as it is."""
    foot_held: bool = False
    """The swing foot's residual is decided once per step: the policy's foot action at the tick
    of lift-off is held to touchdown (``ResidualLayer.act``), as the local method's step decision
    is; the other components act every tick. Off: the paper's, the foot target moved at every
    tick through the swing."""
    lateral_outward: bool = False
    """The foot's lateral residual only widens the step: its component towards the stance leg
    is cut to zero (``ResidualLayer.act``, which knows the stance leg); a zero action still
    gives the core."""
    fast_ahead_m: float | None = None
    """At commands of ``fast_ahead_from_mps`` and above, the foot's forward residual places it
    at most this far ahead of the core's target (m; its rearward side keeps ``foot_m``):
    at 1.3 m/s the core falls when its foot lands further ahead than its own placement (a
    constant +2 cm: 2 of 10 in 60 s) and takes one further back (-2 cm: 0 of 10;
    paper_figures/results.md, "held-fast-command"). None: the full bound at every command."""
    fast_ahead_from_mps: float = 1.2
    """The command (m/s) from which ``fast_ahead_m`` (and ``fast_rear_m``) cap the forward residual."""
    fast_rear_m: float | None = None
    """At the fast commands, the forward residual places the foot at most this far behind the
    core's target (m): the core at 1.15 and at 1.3 m/s falls under a constant -3 cm (10 and 9 of
    10 in 60 s) and walks under -2 cm (paper_figures/results.md, "held-fast-command"). None:
    the rearward side keeps ``foot_m``."""
    fast_scale: float | None = None
    """At the fast commands the whole action (every component) is multiplied by this before it
    is scaled to the bounds, blended in as the caps are (``fast_blend_from_mps``). None: 1."""
    fast_blend_from_mps: float | None = None
    """With a fast cap: from this command the caps close linearly, from the full bound here to
    their values at ``fast_ahead_from_mps`` (a gain schedule on the command, as the core's speed
    regulation has). None: they act whole from ``fast_ahead_from_mps`` and not below."""

    @staticmethod
    def extended() -> "ResidualBounds":
        """The extended action space of the ablation: the paper's six plus the swing duration
        (+-0.08 s of the core's 0.32 s) and the stance ankle's pitch torque (+-40 N m, a fifth
        of the ankle's 200 N m limit)."""
        return ResidualBounds(swing_s=0.08, stance_ankle_nm=40.0)

    @staticmethod
    def push_off() -> "ResidualBounds":
        """The extended action space with the stance ankle's torque up to +-120 N m: enough for
        an ankle push-off late in stance (the core's own push-off experiment added 143 N m and
        walked 1.11 m/s at the 1.3 m/s command; paper_figures/results.md)."""
        return ResidualBounds(swing_s=0.08, stance_ankle_nm=120.0)

    @staticmethod
    def sagittal() -> "ResidualBounds":
        """The paper's action space without the lateral foot-placement residual: the core's
        Eq. 17 sets the step width alone. (The committed global policy narrows the step after a
        lateral push: it lands the foot 0.08-0.13 m out where Eq. 17 asks for 0.19-0.21 m.)"""
        return ResidualBounds(foot_m=(0.15, 0.0, 0.05))

    @staticmethod
    def planar() -> "ResidualBounds":
        """The paper's action space without the swing foot's vertical residual: the foot is placed
        in the ground plane only. The vertical one moves the end of the swing trajectory, and a
        policy that raised it by 1.1 cm (a 0.22 action of 0.05 m, above the core's 1.9 mm
        touchdown depth) landed 20 ms late on every step, and at the fast cadence late enough for
        one long step that set off a fall (paper_figures/results.md, "held-fast-command")."""
        return ResidualBounds(foot_m=(0.15, 0.10, 0.0))

    @staticmethod
    def planar_outward() -> "ResidualBounds":
        """``planar`` with the lateral residual outward only (``lateral_outward``): the policy may
        widen a step beyond Eq. 17's width but not narrow it. Trained in ``planar``, a policy
        narrowed every step by 0.02-0.03 m (a lateral action of 0.22-0.32) until the legs
        touched (paper_figures/results.md, "held-fast-command"); a lateral push is caught by a
        wider step on the pushed side, and the core's ``no_crossing`` bars the inward one anyway."""
        return ResidualBounds(foot_m=(0.15, 0.10, 0.0), lateral_outward=True)

    @staticmethod
    def planar_outward_held() -> "ResidualBounds":
        """``planar_outward`` with the foot residual held from lift-off to touchdown
        (``foot_held``): a policy moved the forward target within each swing (its step mean near
        0) and fell at 1.3 m/s, and with that component's bound set to 0 the same network
        walked (paper_figures/results.md, "held-fast-command")."""
        return ResidualBounds(foot_m=(0.15, 0.10, 0.0), lateral_outward=True, foot_held=True)

    @staticmethod
    def step_length() -> "ResidualBounds":
        """The paper's action space with the swing foot's forward residual alone (neither its
        lateral nor its vertical one): the core's Eq. 17 sets the step width and the core's
        trajectory the landing. Without the vertical residual a policy still narrowed its steps
        until the legs touched (paper_figures/results.md, "held-fast-command")."""
        return ResidualBounds(foot_m=(0.15, 0.0, 0.0))

    @staticmethod
    def step_length_push_off() -> "ResidualBounds":
        """``step_length`` with the push-off's stance ankle torque (+-120 N m; the swing duration's
        component is there, bounded to 0): the energy of a faster gait from the ankle, without
        moving the landing or the width."""
        return ResidualBounds(foot_m=(0.15, 0.0, 0.0), swing_s=0.0, stance_ankle_nm=120.0)

    @staticmethod
    def step_length_cadence() -> "ResidualBounds":
        """``step_length`` with the swing duration's residual (+-0.03 s, every tick; the stance
        ankle's component there, bounded to 0): the core's speed above 1 m/s comes from its
        cadence (167 steps/min at 1.3 m/s against 136 at 1.0), and a `step-length` policy walked
        1.3 m/s at 162 steps/min, 0.10 m/s short (paper_figures/results.md, "held-fast-command")."""
        return ResidualBounds(foot_m=(0.15, 0.0, 0.0), swing_s=0.03, stance_ankle_nm=0.0)

    @staticmethod
    def step_length_capped() -> "ResidualBounds":
        """``step_length`` with the forward residual's ahead side capped at +1 cm from 1.2 m/s
        of command up (``fast_ahead_m``; the rearward side keeps its 0.15 m): a safe action set
        at the fast commands, where the fine-tuned policies' forward residual spread to +-9 cm
        and the core falls under +2 cm (paper_figures/results.md, "held-fast-command")."""
        return ResidualBounds(foot_m=(0.15, 0.0, 0.0), fast_ahead_m=0.01)

    @staticmethod
    def step_length_tapered() -> "ResidualBounds":
        """``step_length`` with the forward residual's authority scheduled on the command: the full
        +-0.15 m up to 1.15 m/s, closing linearly to +1 cm ahead and -2 cm behind at 1.3 m/s and
        above, the core's own margin there (a constant +2 cm fells 2-3 of 10, -3 cm 9-10 of 10,
        at 1.15 and 1.3 m/s; paper_figures/results.md, "held-fast-command"). The policies with the
        full bound fell at a held 1.3 m/s where the core walks (29 of 30); with the ahead side
        capped alone, ``step-length-capped``, 7 of 30."""
        return ResidualBounds(foot_m=(0.15, 0.0, 0.0), fast_ahead_m=0.01, fast_rear_m=0.02,
                              fast_ahead_from_mps=1.3, fast_blend_from_mps=1.15)

    @staticmethod
    def step_length_scheduled() -> "ResidualBounds":
        """``step_length`` with the whole residual's authority scheduled on the command: full up to
        1.0 m/s, scaled down linearly to a tenth at 1.3 m/s and above (``fast_scale``). Clamped to
        the core's margin instead (``step-length-tapered``: +1 / -2 cm at 1.3 m/s), a policy
        trained to use the full bound dithered between the two caps and still fell on 0-5 of 10
        there, with the stance rates zeroed as well (paper_figures/results.md, "held-fast-command")."""
        return ResidualBounds(foot_m=(0.15, 0.0, 0.0), fast_scale=0.1, fast_ahead_from_mps=1.3,
                              fast_blend_from_mps=1.0)

    @property
    def fast_capped(self) -> bool:
        """Whether the forward residual's authority depends on the command."""
        return self.fast_ahead_m is not None or self.fast_rear_m is not None

    @property
    def is_extended(self) -> bool:
        return self.swing_s > 0 or self.stance_ankle_nm > 0

    @property
    def action_size(self) -> int:
        return ACTION_SIZE + 2 if self.is_extended else ACTION_SIZE

    def scale(self):
        """(action_size,) float32 tensor of the bounds."""
        import torch

        extra = (self.swing_s, self.stance_ankle_nm) if self.is_extended else ()
        return torch.tensor([*self.foot_m, *self.stance_qd_rad_s, *extra], dtype=torch.float32)


@dataclass(frozen=True)
class LocalBounds:
    """Largest residual per component; each net's action in [-1, 1] scales to these."""

    step_angle_rad: float = 0.15
    """Swing-leg angle beyond the core's placement: at the 1.8 m model's 0.886 m leg, +-0.13 m
    of forward placement, about the global method's 0.15 m foot bound."""
    step_duration_s: float = 0.08
    """Swing duration change, of the core's 0.32 s."""
    knee_timing: float = 0.2
    """Shift of the clearance peak (the knee's turn from flexion to extension), fraction of
    the swing, around the core's 0.5."""
    stance_qd_rad_s: tuple[float, float] = (1.0, 1.0)
    """Stance hip-y and hip-x velocity targets (rad/s), as the global method's."""

    def step_scale(self):
        import torch

        return torch.tensor([self.step_angle_rad, self.step_duration_s, self.knee_timing], dtype=torch.float32)

    def stance_scale(self):
        import torch

        return torch.tensor(self.stance_qd_rad_s, dtype=torch.float32)


def training_env() -> EnvConfig:
    """The exo env of a residual run before ``exo_env_config`` sizes it: random targets, a
    target speed drawn again with every new target, launched as the walking trials are, never
    ended by distance, at random episode ages; Eq. 28 with the speed term as an absolute error
    and the target term on a fixed scale (``eq28_markov``: Markov in what the policy observes)."""
    return EnvConfig(reward="eq28_markov", resample_speed_with_target=True, random_start_age=True,
                     init_forward_speed_mps=(LAUNCH_SPEED_MPS, LAUNCH_SPEED_MPS), max_forward_m=1e9)


ENV_FLAGS_EXCLUDED = ("num_envs", "threads", "target_speeds_mps", "path", "path_lookahead_m", "payload_kg")
"""EnvConfig fields a run derives (``exo_env_config``) or does not train with: no flags."""


@dataclass(frozen=True)
class TrainConfig:
    """One training run."""

    method: str | None = field(default="global", metadata={"choices": METHODS})
    """Residual method on the core controller: global (one net) or local (foot-placement and
    stance nets, trained alternately; one stature, one speed); None with ``gym`` set."""
    gym: str | None = field(default=None, metadata={"metavar": "NAME"})
    """A gymnasium task (e.g. Hopper-v5) trained with PPO alone, without the residual layer."""
    controller: str = field(default="core-clipped", metadata={"choices": CORE_CONTROLLERS})
    """The core under the residual."""
    preset: str = field(default="paper", metadata={"choices": ("paper", "paper_fast_actor", "gym_mujoco")})
    """PPO preset (``ppo.PRESETS``): paper with a method, gym_mujoco with a gym task, unless given;
    the PPO flags below override single settings of it."""
    env: EnvConfig = field(default_factory=training_env)
    """The exo env of training (its size and threads are derived: ``exo_env_config``)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """The resolved PPO settings (the preset with overrides)."""
    bounds: ResidualBounds = field(default_factory=ResidualBounds, metadata={"cli": False})
    """The residual's bounds (``--action-space`` picks a named set)."""
    seed: int = 0
    """Training seed (torch, numpy, the env's reset draws)."""
    iterations: int = 100
    """Train to this many iterations."""
    save_every: int = 25
    """Keep a copy of the policy every this many iterations (policies/iter_K.pt)."""
    compile: bool = False
    """Compile the core controller's tick (about a minute first; faster after)."""
    threads: int = 2
    """CPU threads of the physics and of torch. Measure before running two runs side by side:
    on a 2-core AMD EPYC (AVX2) one run trained as fast with 1 thread as with 2, and two
    1-thread runs at once each ran 5 times slower (paper_figures/results.md, throughput)."""
    workers: int = field(default=1, metadata={"metavar": "K"})
    """Collect in K worker processes of one thread each (TorchRL's ``MultiSyncCollector``;
    ``algos.collect`` lists what changes: the normaliser frozen per batch, a resume restarts the
    episodes); 1: the in-process loop. The global method; ``num_envs`` a multiple of K. Pays
    on a machine with more cores than ``threads``."""
    ray: str | None = field(default=None, metadata={"metavar": "ADDRESS|local"})
    """Collect through TorchRL's ``RayCollector`` instead: ``--workers`` remote collectors on the
    Ray cluster at ADDRESS, or on one started here (``local``); ``pip install -e ".[distributed]"``."""
    steer: float = field(default=0.0, metadata={"metavar": "RATE"})
    """> 0: turn the core's walking heading towards the target at most this fast (rad/s;
    control.steering), in training and in every evaluation of the policy; 0: no steering."""
    symmetric: bool = False
    """A left-right symmetric policy: its input mirrored while the right leg stands, its action
    mirrored back (algos.residual.mirror_input)."""
    action_penalty: float = field(default=0.0, metadata={"metavar": "W"})
    """The global method: add -W mean(a^2) per control step to the reward (a: the policy's
    action in [-1, 1]), a cost on moving the core's gait; 0: none (the paper's reward)."""
    action_rate_penalty: float = field(default=0.0, metadata={"metavar": "W"})
    """The global method: add -W mean((a_t - a_{t-1})^2) over the swing foot's three action
    components per control step (legged_gym's action_rate term), a cost on moving the foot's
    target from tick to tick; 0: none (the paper's reward)."""
    core_params: str | None = field(default=None, metadata={"metavar": "FILE"})
    """The global method: train on the core parameters in FILE (a JSON file like
    ``research/control/params/core_1.8m.json``) instead of the committed file, e.g. a candidate
    correction of the core; the policy file carries them, so every evaluation runs on them."""
    fall_penalty: float = field(default=0.0, metadata={"metavar": "W"})
    """The global method: add -W to the reward on the control step that ends in a fall
    (legged_gym's termination term: its Cassie config prices a fall at 200 steps of the full
    velocity-tracking reward), a cost of a fall that reaches the critic further ahead than the
    reward lost after it; 0: none (the paper's reward)."""
    init_from: str | None = field(default=None, metadata={"metavar": "CHECKPOINT"})
    """Start from another run's networks: a checkpoint.pt (actor, critic, normaliser) or a
    policy.pt (actor and normaliser; the critic starts fresh). The optimiser, iteration count
    and env start fresh: a fine-tuning run (e.g. on another reward)."""
    restart_std: float | None = field(default=None, metadata={"metavar": "STD"})
    """With --init-from: set the actor's exploration std to this (action units) instead of
    keeping the source's (about 0.1 for the committed policies)."""
    critic_warmup_iterations: int = field(default=0, metadata={"flag": "--critic-warmup", "metavar": "K"})
    """With --init-from: the first K iterations update the critic alone, the actor frozen (a
    policy.pt brings no critic); they count in --iterations."""
    eval_every: int = field(default=50, metadata={"metavar": "K"})
    """Every K iterations, and before the first, walk the deterministic policy on the fixed
    evaluation trials (``analysis.training.evaluate``) into eval.csv; 0: none. The command line
    supplies the evaluation; ``train.train`` called without one evaluates nothing."""
    core_only: bool = False
    """The no-learning baseline: the residual's samples replaced by zeros (the core alone) and
    no update, with the same seeds and collection as a training run, so that its curves show
    what the core and the launch give without learning."""
    schedule_block: int = 25
    """Local method: iterations per phase of the alternation (foot-placement net first)."""
    local_bounds: LocalBounds = field(default_factory=LocalBounds, metadata={"cli": False})
    """Local method: the two nets' residual bounds."""

    @property
    def task(self) -> str:
        return f"gym:{self.gym}" if self.gym else f"exo_{self.method}"

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> "TrainConfig":
        """A config from ``to_dict`` output, also one written before the env's settings were
        nested (``config.json`` of older runs and the committed policies)."""
        return from_dict(TrainConfig, migrate(d))


LEGACY_ENV_FIELDS = {"heights_m": "heights_m", "reward": "reward", "speed_range_mps": "target_speed_range_mps",
                     "max_episode_steps": "max_episode_steps", "random_pushes_per_s": "random_pushes_per_s",
                     "random_push_range_n": "random_push_range_n", "push_curriculum": "random_push_curriculum",
                     "random_push_sector": "random_push_sector", "random_push_sector_share": "random_push_sector_share",
                     "random_push_mass_scaled": "random_push_mass_scaled"}
"""TrainConfig fields of runs before 2026-12-21 -> the nested EnvConfig field they became."""


def migrate(d: dict) -> dict:
    """A config dict of any earlier layout in today's: the flat env settings nested under
    ``env``, ``env: "gym:NAME"`` as ``gym: "NAME"``, a bare ``steer: true`` as its 0.5 rad/s."""
    d = dict(d)
    if not isinstance(d.get("env"), dict):
        gym = d.pop("env", None)
        if gym:
            d["gym"] = gym.removeprefix("gym:")
        env = {**asdict(training_env()), "reward": "eq28_tracking", "random_start_age": False}  # as they trained
        for old, new in LEGACY_ENV_FIELDS.items():
            if old in d:
                env[new] = d.pop(old)
        d["env"] = env
    if d.get("steer") is True:  # runs of 2026-12-16 stored a flag for the 0.5 rad/s default
        d["steer"] = STEER_RATE_RAD_S
    return d


def validate(cfg: TrainConfig) -> TrainConfig:
    """Every rule of a run request; a ``ConfigError`` naming the flags of the first one broken."""
    env, p = cfg.env, cfg.ppo
    if cfg.gym is not None:
        if cfg.method is not None:
            raise ConfigError("give one of --method global|local or --gym NAME")
        if not cfg.gym or cfg.gym.startswith("gym:"):
            raise ConfigError(f"--gym takes a gymnasium id such as Hopper-v5, got {cfg.gym!r}")
        if cfg.symmetric:
            raise ConfigError("--symmetric mirrors the exo-biped's residual policy; a gym task has none")
    elif cfg.method not in METHODS:
        raise ConfigError(f"unknown method {cfg.method!r}; choose one of {', '.join(METHODS)}")
    if cfg.method == "local":
        given = [name for name, on in (("--steer", cfg.steer), ("--init-from", cfg.init_from),
                                         ("--symmetric", cfg.symmetric), ("--critic-warmup", cfg.critic_warmup_iterations),
                                         ("--action-space", cfg.bounds != ResidualBounds())) if on]
        if given:
            raise ConfigError(f"the local method takes no {', '.join(given)}")
    for name in ("num_envs", "steps_per_env", "minibatch_size", "minibatches_per_iteration"):
        if getattr(p, name) < 1:
            raise ConfigError(f"{field_flag(PPOConfig, name)} must be >= 1, got {getattr(p, name)}")
    for name in ("actor_lr", "critic_lr", "init_std", "max_grad_norm"):
        if not getattr(p, name) > 0:
            raise ConfigError(f"{field_flag(PPOConfig, name)} must be > 0, got {getattr(p, name)}")
    if not (0 < p.gamma <= 1 and 0 <= p.lmbda <= 1 and 0 < p.clip_epsilon < 1):
        raise ConfigError("need 0 < --gamma <= 1, 0 <= --lmbda <= 1 and 0 < --clip-epsilon < 1")
    if not p.hidden or min(p.hidden) < 1:
        raise ConfigError(f"--hidden takes layer widths >= 1, got {p.hidden}")
    for name in ("iterations", "save_every", "threads", "schedule_block"):
        if getattr(cfg, name) < 1:
            raise ConfigError(f"{field_flag(TrainConfig, name)} must be >= 1, got {getattr(cfg, name)}")
    if cfg.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {cfg.workers}")
    if cfg.ray is not None and not cfg.ray:
        raise ConfigError("--ray takes a Ray cluster's address or local")
    if cfg.workers > 1 or cfg.ray:
        if cfg.method != "global":
            raise ConfigError(f"--workers {cfg.workers}{' --ray' if cfg.ray else ''} collects for the global method; "
                              + ("the local method alternates its two nets in one process" if cfg.method == "local"
                                 else "a gym task trains in one process"))
        if p.num_envs % cfg.workers:
            raise ConfigError(f"--num-envs {p.num_envs} must be a multiple of --workers {cfg.workers} "
                              "(each worker steps an equal share)")
    for name, what in (("action_penalty", "weighs the global method's residual action"),
                       ("action_rate_penalty", "weighs the global method's residual action"),
                       ("fall_penalty", "prices the global method's falls")):  # the reward's added terms
        w, flag = getattr(cfg, name), "--" + name.replace("_", "-")
        if not (math.isfinite(w) and w >= 0):
            raise ConfigError(f"{flag} is a weight >= 0, got {w}")
        if w > 0 and cfg.method != "global":
            raise ConfigError(f"{flag} {what}; give --method global")
    if cfg.core_params is not None:
        if cfg.method != "global" or cfg.gym:
            raise ConfigError("--core-params sets the core under the global method's residual; give --method global")
        if not Path(cfg.core_params).is_file():
            raise ConfigError(f"--core-params: no such file {cfg.core_params!r}")
    if cfg.steer < 0:
        raise ConfigError(f"--steer is a turn rate >= 0 rad/s, got {cfg.steer}")
    if cfg.restart_std is not None:
        if not cfg.init_from:
            raise ConfigError("--restart-std resets the std of an --init-from policy; a new run takes the preset's")
        if not cfg.restart_std > 0:
            raise ConfigError(f"--restart-std must be > 0, got {cfg.restart_std}")
    if cfg.critic_warmup_iterations < 0:
        raise ConfigError(f"--critic-warmup must be >= 0, got {cfg.critic_warmup_iterations}")
    if cfg.critic_warmup_iterations:
        if not cfg.init_from:
            raise ConfigError("--critic-warmup fits the critic of an --init-from policy before its actor moves; "
                              "a new run has no policy to hold")
        if not 0 < cfg.critic_warmup_iterations < cfg.iterations:
            raise ConfigError(f"--critic-warmup {cfg.critic_warmup_iterations} leaves the actor no iteration of "
                              f"the {cfg.iterations}")
    if cfg.eval_every < 0:
        raise ConfigError(f"--eval-every must be >= 0 (0: no evaluation), got {cfg.eval_every}")
    if cfg.core_only and (cfg.gym or cfg.init_from):
        raise ConfigError("--core-only is the core alone under a residual run's collection; it takes no "
                          + ("--gym task" if cfg.gym else "--init-from policy"))
    _validate_env(env)
    return cfg


def _validate_env(env: EnvConfig) -> None:
    if not env.heights_m:
        raise ConfigError("--height takes at least one stature")
    for h in env.heights_m:
        try:
            check_height(h)
        except HeightOutOfRangeError as e:
            raise ConfigError(f"--height: {e}") from None
    if env.reward not in REWARD_PRESETS:
        raise ConfigError(f"unknown reward preset {env.reward!r}; choose one of {', '.join(REWARD_PRESETS)}")
    lo, hi = env.target_speed_range_mps
    if not 0 < lo <= hi < 3:
        raise ConfigError(f"--target-speeds: need 0 < LOW <= HIGH < 3 m/s, got {lo}:{hi}")
    if env.max_episode_steps < 1:
        raise ConfigError(f"--max-episode-steps must be >= 1, got {env.max_episode_steps}")
    if not 0 <= env.speed_tracking_weight < float("inf"):  # NaN fails too
        raise ConfigError(f"--speed-tracking-weight must be a finite number >= 0, got {env.speed_tracking_weight}")
    if not 0 <= env.held_speed_fraction <= 1:  # NaN fails too
        raise ConfigError(f"--held-speed-fraction must be in [0, 1], got {env.held_speed_fraction}")
    if env.held_speed_range_mps is not None:
        lo, hi = env.held_speed_range_mps
        if not 0 < lo <= hi < 3:
            raise ConfigError(f"--held-speeds: need 0 < LOW <= HIGH < 3 m/s, got {lo}:{hi}")
        if env.held_speed_fraction == 0:
            raise ConfigError("--held-speeds draws the held envs' speeds: give --held-speed-fraction > 0 with it")
    rate, (low, high) = env.random_pushes_per_s, env.random_push_range_n
    if rate < 0 or not 0 <= low <= high:
        raise ConfigError(f"need --pushes >= 0 per s and --push-range 0 <= LOW <= HIGH N, got {rate} and {low}:{high}")
    if rate == 0 and (env.random_push_curriculum or env.random_push_mass_scaled or env.random_push_sector_share):
        needs = [f for f, on in (("--push-curriculum", env.random_push_curriculum),
                                 ("--push-mass-scaled", env.random_push_mass_scaled),
                                 ("--push-sector-share", env.random_push_sector_share)) if on]
        raise ConfigError(f"{', '.join(needs)} needs random pushes: give --pushes RATE --push-range LOW:HIGH")
    if env.random_push_sector_share:
        a, b = env.random_push_sector
        if not (-2 * math.pi <= a < b <= 2 * math.pi and 0 < env.random_push_sector_share <= 1):
            raise ConfigError(f"need --push-sector LOW:HIGH with -2 pi <= LOW < HIGH <= 2 pi rad and "
                              f"0 < --push-sector-share <= 1, got {a}:{b} and {env.random_push_sector_share}")
        if env.random_push_curriculum:
            raise ConfigError("--push-sector-share draws uniform pushes in a sector; the --push-curriculum draws "
                              "its own")


def bounds_for(action_space: str | None) -> ResidualBounds:
    """The named action space's bounds (``ACTION_SPACES``)."""
    if action_space not in (None, *ACTION_SPACES):
        raise ConfigError(f"unknown action space {action_space!r}; choose one of {', '.join(ACTION_SPACES)}")
    if action_space in (None, "paper"):
        return ResidualBounds()
    return getattr(ResidualBounds, action_space.replace("-", "_"))()


def bf16_matmul_supported() -> bool:
    """Whether this CPU multiplies bfloat16 matrices in hardware (oneDNN's check: AVX512-BF16,
    AMX, or AVX512 cores); without it ``bf16_update`` emulates them, about 16 times slower than
    float32 (measured on an AVX2 machine, results.md, training throughput)."""
    import torch

    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def resolve(method: str | None = "global", gym: str | None = None, preset: str | None = None,
            action_space: str | None = None, **overrides) -> TrainConfig:
    """A TrainConfig from a method or a gym task (``"Hopper-v5"``; ``"gym:Hopper-v5"`` too), a
    PPO preset (default: ``paper`` for a residual method, ``gym_mujoco`` for a gym task), an
    action space and overrides by field name: of TrainConfig, of its EnvConfig (or the names
    earlier runs used, ``LEGACY_ENV_FIELDS``) or of PPOConfig. None means "not given". The
    local method defaults to one stature (1.8 m) and one speed (1.0 m/s)."""
    overrides = {k: v for k, v in overrides.items() if v is not None}
    if gym is not None:
        gym, method = gym.removeprefix("gym:"), None
    preset = preset or ("gym_mujoco" if gym else "paper")
    if preset not in PRESETS:
        raise ConfigError(f"unknown PPO preset {preset!r}; choose one of {', '.join(PRESETS)}")
    env_names = {f.name for f in fields(EnvConfig)}
    ppo_names = {f.name for f in fields(PPOConfig)}
    env_changes = {LEGACY_ENV_FIELDS.get(k, k): overrides.pop(k) for k in list(overrides)
                   if k in LEGACY_ENV_FIELDS or (k in env_names and k not in ("threads", "num_envs"))}
    ppo_changes = {k: overrides.pop(k) for k in list(overrides) if k in ppo_names}
    ppo_changes.setdefault("bf16_update", bf16_matmul_supported())  # not given: the hardware's choice
    if method == "local":
        env_changes.setdefault("heights_m", (NOMINAL_HEIGHT_M,))
        env_changes.setdefault("target_speed_range_mps", (1.0, 1.0))
    unknown = sorted(set(overrides) - {f.name for f in fields(TrainConfig)})
    if unknown:
        raise ConfigError(f"TrainConfig has no field {', '.join(unknown)}")
    env = replace(overrides.pop("env", training_env()), **{k: tuple(v) if isinstance(v, list) else v
                                                           for k, v in env_changes.items()})
    return validate(TrainConfig(method=method, gym=gym, preset=preset, env=env,
                                ppo=replace(PRESETS[preset], **ppo_changes),
                                bounds=overrides.pop("bounds", bounds_for(action_space)), **overrides))

"""A user's own controller (``--controller MODULE:FACTORY``): the contract, its errors, the
worked example, and gait metrics from the contacts where the controller keeps no gait phase."""

import json
import sys

import numpy as np
import pytest
import torch

from research.analysis import impact
from research.analysis.impact import Escalation
from research.analysis.walking import ContactGait, run_walk
from research.control.core import CoreController, load_params
from research.control.custom import CustomControllerError, NotSteerableError, load_factory, make_custom, parse_spec
from research.examples.hip_assist import HipAssist
from research.envs.exo_env import CONTROL_DT, EnvConfig, ExoBipedEnv
from research.envs.mjcf import JOINT_NAMES, SIDES

EXAMPLE = "research.examples.hip_assist:make"

USER_MODULE = '''
import torch
from research.control.core import CoreController, load_params


class Hidden:
    """The committed core behind a state that shows no gait phase and no heading."""

    def __init__(self, heights_m):
        self.core = CoreController(heights_m, load_params("core-clipped"))

    def initial_state(self, obs):
        return [self.core.initial_state(obs)]

    def __call__(self, obs, state):
        action, inner, raw = self.core(obs, state[0])
        return action, [inner], {}


def hidden(heights_m):
    return Hidden(heights_m)


class Broken(Hidden):
    def __init__(self, heights_m, fault):
        super().__init__(heights_m)
        self.fault = fault

    def __call__(self, obs, state):
        action, state, raw = super().__call__(obs, state)
        action = dict(action.items())
        if self.fault == "missing":
            del action["kd"]
        elif self.fault == "shape":
            action["tau_ff"] = action["tau_ff"][:, :6]
        elif self.fault == "nan":
            action["q_target"] = action["q_target"] * float("nan")
        elif self.fault == "pair":
            return action, state
        return action, state, raw


def missing(h):
    return Broken(h, "missing")


def shape(h):
    return Broken(h, "shape")


def nan(h):
    return Broken(h, "nan")


def pair(h):
    return Broken(h, "pair")


def no_state(h):
    return object()


def raises(h):
    raise RuntimeError("no device attached")


def gym_zero(h):
    import numpy as np
    from research.control.custom import GymPolicy

    return GymPolicy(lambda obs: np.zeros((len(obs), 36), np.float32))


def gym_wrong(h):
    import numpy as np
    from research.control.custom import GymPolicy

    return GymPolicy(lambda obs: np.zeros((len(obs), 12), np.float32))


class LateFail(Hidden):
    def __call__(self, obs, state):
        self.n = getattr(self, "n", 0) + 1
        if self.n > 3:
            raise KeyError("no such sensor")
        return super().__call__(obs, state)


def late_fail(h):
    return LateFail(h)


class NoStart(Hidden):
    def initial_state(self, obs):
        raise RuntimeError("calibration missing")


def no_start(h):
    return NoStart(h)


def the_class(h):
    return Hidden


not_callable = 3
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_exo_ctrl.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("my_exo_ctrl", None)
    yield "my_exo_ctrl"
    sys.modules.pop("my_exo_ctrl", None)


def _obs(n=2):
    env = ExoBipedEnv(EnvConfig(num_envs=n), seed=0)
    return env, env.reset()


def test_the_example_with_no_assist_is_the_core_and_its_assist_acts_on_the_swing_hip_only():
    env, obs = _obs()
    core = CoreController([1.8, 1.8], load_params("core-clipped"))
    none, some = HipAssist([1.8, 1.8], assist_nm=0.0), HipAssist([1.8, 1.8], assist_nm=25.0)
    s_core, s_none, s_some = (c.initial_state(obs) for c in (core, none, some))
    assisted = 0
    for _ in range(40):
        a_core, s_core, raw = core(obs, s_core)
        a_none, s_none, _ = none(obs, s_none)
        a_some, s_some, _ = some(obs, s_some)
        for k in a_core.keys():
            assert torch.equal(a_core[k], a_none[k]), k
        diff = a_some["tau_ff"] - a_core["tau_ff"]
        g = s_core.gait
        swing_col = torch.tensor([JOINT_NAMES.index(f"{SIDES[int(leg)]}_hip_y") for leg in g.swing])
        rows = torch.arange(2)
        others = diff.abs().clone()
        others[rows, swing_col] = 0.0
        assert float(others.max()) == 0.0  # nothing but the swing leg's hip flexion (+)
        assert torch.all((diff[rows, swing_col] >= -1e-4) & (diff[rows, swing_col] <= 25.0 + 1e-4))
        assisted += int((diff[rows, swing_col] > 1.0).sum())
        obs = env.step(obs.update(a_core))["next"]
    assert assisted > 0  # single support came, and the assist with it
    env.close()


def test_bad_factories_are_one_line_errors(user_module):
    for spec, message in ((f"{user_module}", "expected MODULE:FACTORY"), ("no_such_module_xyz:make", "cannot import"),
                          (f"{user_module}:absent", "no callable 'absent'"),
                          (f"{user_module}:not_callable", "no callable 'not_callable'")):
        with pytest.raises(CustomControllerError, match=message):
            load_factory(spec)
    with pytest.raises(CustomControllerError, match="has no initial_state"):
        make_custom(f"{user_module}:no_state", [1.8])
    with pytest.raises(CustomControllerError, match="the factory failed: RuntimeError: no device attached"):
        make_custom(f"{user_module}:raises", [1.8])


def test_keyword_arguments_reach_the_factory():
    assert parse_spec("pkg.mod:make(assist_nm=20, name='a', pair=(1, 2))") == (
        "pkg.mod", "make", {"assist_nm": 20, "name": "a", "pair": (1, 2)})
    ctrl = make_custom("research.examples.hip_assist:make(assist_nm=2.5)", [1.8])
    assert ctrl.ctrl.assist_nm == 2.5
    for spec, message in (("pkg.mod:make(20)", "only keyword arguments"), ("pkg.mod:make(x=open('f'))", "not a literal"),
                          ("pkg.mod:make(**d)", "no \\*\\*kwargs"), ("pkg.mod:make(x=1", "cannot read")):
        with pytest.raises(CustomControllerError, match=message):
            parse_spec(spec)
    with pytest.raises(CustomControllerError, match="the factory failed: TypeError"):
        make_custom("research.examples.hip_assist:make(gain=3)", [1.8])


@pytest.mark.parametrize("fault, message", [("missing", "lacks kd"), ("shape", r"must be a \(2, 12\) tensor"),
                                            ("nan", "not finite"), ("pair", r"return \(action, state, raw\)")])
def test_a_tick_that_breaks_the_contract_is_caught_on_the_first_tick(user_module, fault, message):
    env, obs = _obs()
    ctrl = make_custom(f"{user_module}:{fault}", [1.8, 1.8])
    with pytest.raises(CustomControllerError, match=message):
        ctrl(obs, ctrl.initial_state(obs))
    env.close()


def test_contact_gait_counts_a_bouncing_landing_once():
    gait = ContactGait(1)
    air = int(round(0.2 / CONTROL_DT))
    # planted, the right foot lifts for 0.2 s, lands, bounces off for one tick, stays down.
    seq = [(1, 1)] * 3 + [(1, 0)] * air + [(1, 1), (1, 0), (1, 1), (1, 1)]
    out = [gait(np.array([c], bool)) for c in seq]
    touchdowns = [i for i, (_, _, td, _) in enumerate(out) if td[0]]
    assert touchdowns == [3 + air]
    assert out[3 + air][3][0] == 1  # the right foot carries the body from its landing on
    assert out[5][0][0] and out[5][1][0] == 1  # single support on the left, the right foot swinging
    # two envs, both feet landing in one tick after a flight phase: the swinging foot takes over
    gait = ContactGait(2)
    gait(np.array([[1, 1], [1, 1]], bool))
    for _ in range(air):
        gait(np.array([[1, 0], [0, 0]], bool))
    single, swing, td, stance = gait(np.array([[1, 1], [1, 1]], bool))
    assert td.tolist() == [True, True] and stance.tolist() == [1, 1]


@pytest.mark.slow  # two 10 s walks (~45 s): the cadence agrees within a step over 6 s of settled gait
def test_gait_metrics_from_contacts_agree_with_the_cores_phase(user_module):
    """The core walked twice on the same seeds: once showing its gait phase, once behind a
    state that hides it, so that the steps come from the contacts."""
    kw = dict(seconds=10.0, seeds=2, settle_s=4.0, progress=False, path="straight")
    own = run_walk("core-clipped", **kw)
    hidden = run_walk(f"{user_module}:hidden", **kw)
    assert own["falls"] == hidden["falls"] == 0
    assert hidden["mean_speed_mps"] == own["mean_speed_mps"]  # the same trajectory
    assert hidden["step_length_m"] == pytest.approx(own["step_length_m"], abs=0.01)
    one_step = 60.0 / (kw["seconds"] - kw["settle_s"])  # steps/min of one touchdown more or less per seed
    assert hidden["cadence_steps_per_min"] == pytest.approx(own["cadence_steps_per_min"], abs=one_step)
    assert hidden["min_swing_clearance_m"] == pytest.approx(own["min_swing_clearance_m"], abs=0.03)
    assert "touchdown_target_error_m" in own and "touchdown_target_error_m" not in hidden  # no target given


def test_a_user_controller_runs_the_impact_scan(user_module, tmp_path):
    esc = Escalation(first_n=1500.0, max_n=1500.0, settle_s=2.0, timeout_s=2.0)
    out = tmp_path / "scan.csv"
    r = impact.impact_scan(f"{user_module}:hidden", 1.8, directions=[1.0], repeats=1, esc=esc, out=out,
                           progress=False)
    assert r["controller"] == f"{user_module}:hidden"
    assert out.read_text().splitlines()[1].startswith(f"{user_module}:hidden,1.8,1.0")
    assert r["directions"][0]["eq14_engaged_fraction"] is None  # the controller reports no cone


def test_the_cli_walks_the_example_and_rejects_bad_specs(cli, tmp_path):
    r = cli("walk", "--controller", EXAMPLE, "--seconds", "3", "--seeds", "2", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["controller"] == EXAMPLE and out["falls"] == 0
    for spec, message in (("no_such_module_xyz:make", "cannot import no_such_module_xyz"),
                          ("research.examples.hip_assist:absent", "has no callable 'absent'")):
        r = cli("impact-scan", "--controller", spec, "--out", str(tmp_path / "x.csv"))
        assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x.csv").exists()
    r = cli("walk", "--controller", EXAMPLE, "--checkpoint", "x.pt", "--seconds", "1")
    assert r.returncode == 2 and "--checkpoint is for a learned controller" in r.stderr


def test_a_gym_policy_runs_as_a_trial_controller(user_module):
    from research.envs.gym_env import ExoBipedGymEnv, joint_command, observation_vector

    env, obs = _obs(3)
    gym = ExoBipedGymEnv()
    x = observation_vector(obs)
    assert x.shape == (3,) + gym.observation_space.shape  # the gym env's layout, batched
    assert np.array_equal(x[1, :3], obs["torso_pos"][1].numpy()) and np.array_equal(x[1, -6:], obs["sole_grf"][1].numpy())
    a = np.arange(3 * 36, dtype=np.float32).reshape(3, 36) / 100
    cmd = joint_command(a)
    zero = env.zero_action()
    assert torch.equal(cmd["q_target"][1], torch.as_tensor(a[1, :12])) and torch.equal(cmd["tau_ff"][2],
                                                                                          torch.as_tensor(a[2, 24:]))
    assert torch.equal(cmd["kp"], zero["kp"]) and torch.equal(cmd["kd"], zero["kd"])
    gym.close()
    env.close()
    # holding the straight standing pose: it runs, and the metrics come from the contacts
    r = run_walk(f"{user_module}:gym_zero", seconds=2.0, seeds=2, settle_s=1.0, progress=False, path="straight")
    assert r["seeds"] == 2 and "falls" in r
    with pytest.raises(CustomControllerError, match=r"\(2, 64\) batch: actions must be \(N, 36\)"):
        run_walk(f"{user_module}:gym_wrong", seconds=1.0, seeds=2, settle_s=0.5, progress=False)


def test_errors_in_user_code_are_one_line_errors(cli, user_module, tmp_path):
    env, obs = _obs()
    with pytest.raises(CustomControllerError, match="initial_state failed: RuntimeError: calibration missing"):
        make_custom(f"{user_module}:no_start", [1.8, 1.8]).initial_state(obs)
    with pytest.raises(CustomControllerError, match="returned the class Hidden"):
        make_custom(f"{user_module}:the_class", [1.8])
    env.close()
    with pytest.raises(NotSteerableError, match="not the core's ControllerState"):
        from research.analysis import waypoints

        waypoints.waypoints(f"{user_module}:hidden", paths=["step"], seeds=1, steer=True, progress=False)
    # on the command line: a tick that raises later in the trial exits 2 with one line, and writes nothing
    log = tmp_path / "log.csv"
    r = cli("walk", "--controller", f"{user_module}:late_fail", "--seconds", "2", "--seeds", "1", "--log", str(log))
    assert r.returncode == 2 and "tick 3 failed: KeyError" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not log.exists()


def test_the_example_under_the_committed_policy_with_no_assist_is_the_policy():
    from research.algos.policy import load_policy

    env, obs = _obs()
    policy, assisted = load_policy([1.8, 1.8]), HipAssist([1.8, 1.8], assist_nm=0.0, base="global")
    assert assisted.steers == policy.steers
    s_p, s_a = policy.initial_state(obs), assisted.initial_state(obs)
    for _ in range(20):
        a_p, s_p, _ = policy(obs, s_p)
        a_a, s_a, _ = assisted(obs, s_a)
        for k in a_p.keys():
            assert torch.equal(a_p[k], a_a[k]), k
        obs = env.step(obs.update(a_p))["next"]
    env.close()
    with pytest.raises(ValueError, match="base must be core-clipped or global"):
        HipAssist([1.8], base="local")

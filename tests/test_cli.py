"""Smoke tests: the command-line front end and the reproduce script. Each command runs in this
process through ``research.cli.main`` (the ``cli`` fixture); a few go through the installed
``research`` command in a subprocess, for what only a process shows: its exit status and stderr."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tests.conftest import research_command

ROOT = Path(__file__).resolve().parents[1]


def test_model_json_reports_table_1(cli):
    r = cli("model", "--height", "1.8", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["height_m"] == 1.8 and out["timestep_s"] == 0.002
    assert out["human_mass_kg"] == pytest.approx(77.825) and out["device_mass_kg"] == pytest.approx(13.0)
    assert out["segments"]["torso"] == {"mass_kg": 50.85, "size_m": [0.18, 0.36, 0.72]}
    assert out["segments"]["backpack"]["mass_kg"] == 5.0
    assert out["leg_length_m"] == pytest.approx(0.441 + 0.414 + 0.03)


@pytest.mark.parametrize("height", ["1.29", "2.31", "tall"])
def test_bad_height_exits_2_and_writes_nothing(cli, tmp_path, height):
    mjcf = tmp_path / "m.xml"
    r = cli("model", "--height", height, "--mjcf", str(mjcf), "--png", str(tmp_path / "m.png"))
    assert r.returncode == 2
    assert "supported range [1.3, 2.3]" in r.stderr or "not a number" in r.stderr
    assert "Traceback" not in r.stderr
    assert not any(tmp_path.iterdir())


INSTALLED = {
    # name: (argv after `research`, exit status, text on stderr (stdout for --help))
    "bad-controller": (["walk", "--controller", "pid", "--seconds", "1"], 2, "unknown controller 'pid'"),
    "bad-height": (["model", "--height", "2.31", "--mjcf", "{tmp}/m.xml"], 2, "supported range [1.3, 2.3]"),
    "missing-checkpoint": (["impact-scan", "--controller", "global", "--checkpoint", "{tmp}/none.pt", "--out",
                            "{tmp}/out.csv"], 2, "no policy checkpoint"),
    "help": (["--help"], 0, "usage: research"),
}


@pytest.fixture(scope="module")
def installed_runs(tmp_path_factory):
    """Every case of INSTALLED through the installed command, started at once (each process
    spends its seconds importing torch, TorchRL and MuJoCo; two cores share four)."""
    tmp = tmp_path_factory.mktemp("installed")
    procs = {}
    for name, (args, _, _) in INSTALLED.items():
        (tmp / name).mkdir()
        argv = [a.format(tmp=tmp / name) for a in args]
        procs[name] = subprocess.Popen([*research_command(), *argv], cwd=ROOT, stdout=subprocess.PIPE,
                                       stderr=subprocess.PIPE, text=True)
    runs = {}
    for name, p in procs.items():
        out, err = p.communicate(timeout=300)
        runs[name] = (p.returncode, out, err, tmp / name)
    return runs


@pytest.mark.parametrize("name", list(INSTALLED))
def test_the_installed_command_exits_with_one_line(installed_runs, name):
    code, out, err, tmp = installed_runs[name]
    _, expected_code, message = INSTALLED[name]
    assert code == expected_code, err
    assert message in (out if name == "help" else err) and "Traceback" not in err, err
    if code == 2:
        assert err.splitlines()[-1].startswith("research ") and ": error: " in err.splitlines()[-1]
    assert not any(tmp.iterdir())  # nothing written


def test_model_writes_mjcf_and_picture(cli, tmp_path):
    r = cli("model", "--height", "2.0", "--mjcf", str(tmp_path / "m.xml"), "--png", str(tmp_path / "m.png"))
    assert r.returncode == 0, r.stderr
    import mujoco

    assert mujoco.MjModel.from_xml_path(str(tmp_path / "m.xml")).nu == 36
    assert (tmp_path / "m.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_render_draws_the_body():
    from research.envs.render import render_standing

    image = render_standing(1.8, width=160, height=240)
    assert image.shape == (240, 160, 3)
    # The skin-coloured torso is in the picture, not just sky and floor.
    skin = (abs(image[..., 0].astype(int) - 200) < 40) & (image[..., 2] < 170) & (image[..., 0] > image[..., 2] + 30)
    assert skin.sum() > 200


def _reproduce():
    sys.path.insert(0, str(ROOT / "paper_figures"))
    import reproduce

    return reproduce


def test_reproduce_quick(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert _reproduce().main(["--quick", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "fig_1_statures.png").exists() and (tmp_path / "exo_biped_1.8m.xml").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["walk", "--controller", "pid"], "unknown controller 'pid'"),
        (["walk", "--height", "2.5"], "supported range"),
        (["push", "--force", "-300"], "--force must be a finite number in [0, 2000] N"),
        (["push", "--force", "300", "--direction", "nan"], "must be finite"),
    ],
)
def test_walk_and_push_reject_bad_input(cli, args, message):
    r = cli(*args)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr


def test_walk_runs_and_reports_the_gait_metrics(cli, tmp_path):
    log = tmp_path / "walk.csv"
    r = cli("walk", "--seconds", "0.4", "--seeds", "2", "--log", str(log), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["controller"] == "core-clipped" and out["seeds"] == 2 and len(out["fell_at_s"]) == 2
    header = log.read_text().splitlines()[0].split(",")
    assert header[:8] == ["seed", "t", "torso_x", "torso_y", "torso_z", "com_x", "com_y", "com_z"]
    assert len(log.read_text().splitlines()) == 1 + 2 * 20


@pytest.mark.parametrize(
    "args, message",
    [
        (["impact-scan", "--controller", "pid"], "unknown controller 'pid'"),
        (["impact-scan", "--directions", "1:0:0.1"], "non-empty range"),
        (["impact-scan", "--directions", "0:1:0"], "STEP > 0"),
        (["impact-scan", "--first", "-25"], "--first must be a finite number in (0, 2000] N"),
        (["stature-scan", "--height", "1.2"], "supported range"),
        (["persistent-force", "--forces", "20,-5"], "--forces must be a finite number in [0, 200] N"),
        (["persistent-force", "--directions", "up"], "unknown ['up']"),
        (["waypoints", "--path", "spiral"], "unknown paths ['spiral']"),
        (["waypoints", "--checkpoint", "no/such/policy.pt"], "no policy checkpoint"),
        (["speed-range", "--speeds", "1.3:0.7:0.1"], "non-empty"),
    ],
)
def test_protocols_reject_bad_input_and_write_nothing(cli, tmp_path, args, message):
    out = tmp_path / "out.csv"
    r = cli(*args, "--out", str(out))
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not out.exists()


def test_reproduce_names_a_missing_csv(tmp_path, capsys):
    reproduce = _reproduce()
    import fig_9

    with pytest.raises(FileNotFoundError, match="research persistent-force"):
        fig_9.draw(tmp_path / "f.png", tmp_path / "absent.csv")
    with pytest.raises(SystemExit) as e:
        reproduce.main(["--only", "spiral"])
    assert e.value.code == 2 and "unknown protocols" in capsys.readouterr().err


def test_train_action_space_choices_are_the_trainers():
    """The parser writes the choices out (building it imports no torch); they must stay the trainer's."""
    from research.algos.train import ACTION_SPACES
    from research.cli import build_parser

    train = build_parser()._subparsers._group_actions[0].choices["train"]
    action = next(a for a in train._actions if "--action-space" in a.option_strings)
    assert tuple(action.choices) == ACTION_SPACES


def _fake_run(d, seed, iterations, method="global", core_only=False, evals=()):
    """A run dir as a trainer leaves it: config.json, progress.csv and eval.csv rows at ``evals``."""
    d.mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({"seed": seed, "method": method, "preset": "paper",
                                               "core_only": core_only, "env": {"heights_m": [1.8]}}))
    lines = ["iteration,env_steps,mean_step_reward,mean_speed_error_mps,falls"]
    lines += [f"{k},{k * 5120},{0.1 * k},0.2,0" for k in range(1, iterations + 1)]
    (d / "progress.csv").write_text("\n".join(lines) + "\n")
    if evals:
        lines = ["iteration,env_steps,eval_speed_error_mps,eval_speed_error_1.0_mps,eval_walk_falls,eval_push_falls"]
        lines += [f"{k},{k * 5120},{0.3 - 0.01 * k * (not core_only)},0.1,0,{2 * core_only}" for k in evals]
        (d / "eval.csv").write_text("\n".join(lines) + "\n")
    return d


def test_fig_6_chains_the_default_stages_end_to_end(tmp_path):
    sys.path.insert(0, str(ROOT / "paper_figures"))
    import fig_6

    chain = [_fake_run(tmp_path / f"s0_{stage}", 0, n, evals=(0, n))
             for stage, n in zip(fig_6.CHAIN_STAGES, (3, 2, 4, 2))]
    out = fig_6.collect_chain([chain], tmp_path / "chain.csv")
    rows = list(csv.DictReader(out.open()))
    assert [int(r["iteration"]) for r in rows] == list(range(1, 12))  # 3 + 2 + 4 + 2, running on
    assert [r["stage"] for r in rows] == ["statures"] * 3 + ["steered"] * 2 + ["pushes"] * 4 + ["explore"] * 2
    assert int(rows[-1]["env_steps"]) == 11 * 5120
    evals = list(csv.DictReader((tmp_path / "chain_eval.csv").open()))
    assert [int(r["iteration"]) for r in evals] == [0, 3, 3, 5, 5, 9, 9, 11]  # each stage's 0 is where the last ended
    with pytest.raises(ValueError, match="a chain is 4 run dirs"):
        fig_6.collect_chain([chain[:2]], tmp_path / "bad.csv")
    branch = _fake_run(tmp_path / "s1_explore", 1, 2)  # the final stage's seeds share the earlier stages
    again = list(csv.DictReader(fig_6.collect_chain([chain, [*chain[:3], branch]], tmp_path / "two.csv").open()))
    assert {r["seed"] for r in again} == {"0", "1"}
    assert fig_6.draw(tmp_path / "f.png", chain_path=out, chain_eval_path=tmp_path / "chain_eval.csv").is_file()
    # the core-only baselines sit at their stage's iterations, named <stage>_core_only
    core = [_fake_run(tmp_path / f"core_{stage}", 0, n, core_only=True, evals=(0, n))
            for stage, n in (("statures", 3), ("explore", 2))]
    with_core = fig_6.collect_chain([chain], tmp_path / "core.csv", baselines={"statures": [core[0]],
                                                                              "explore": [core[1]]})
    rows = list(csv.DictReader(with_core.open()))
    assert [int(r["iteration"]) for r in rows if r["stage"] == "statures_core_only"] == [1, 2, 3]
    assert [int(r["iteration"]) for r in rows if r["stage"] == "explore_core_only"] == [10, 11]  # after 3 + 2 + 4
    evals = list(csv.DictReader((tmp_path / "core_eval.csv").open()))
    assert [int(r["iteration"]) for r in evals if r["stage"] == "explore_core_only"] == [9, 11]
    assert fig_6.draw(tmp_path / "g.png", chain_path=with_core, chain_eval_path=tmp_path / "core_eval.csv").is_file()
    with pytest.raises(ValueError, match="a baseline for stage 'walking'"):
        fig_6.collect_chain([chain], tmp_path / "bad2.csv", baselines={"walking": [core[0]]})


def test_fig_6_collects_a_retrain_folder_with_its_core_only_baselines(tmp_path, monkeypatch):
    sys.path.insert(0, str(ROOT / "paper_figures"))
    import fig_6

    from research.algos import experiments

    runs = tmp_path / "runs"
    for name, method in (("local", "local"), ("global_1.8m_ablation", "global")):
        for core in (False, True):
            _fake_run(experiments.run_dir(runs, name, 0, core), 0, 4, method, core, evals=(0, 2, 4))
    monkeypatch.setattr(fig_6, "DATA", tmp_path / "t.csv")
    monkeypatch.setattr(fig_6, "EVAL_DATA", tmp_path / "e.csv")
    written = fig_6.collect_runs(runs)
    assert written == [tmp_path / "t.csv"]  # no chain runs here
    methods = {r["method"] for r in csv.DictReader((tmp_path / "t.csv").open())}
    assert methods == {"local", "local_core_only", "global", "global_core_only"}
    evals = list(csv.DictReader((tmp_path / "e.csv").open()))
    assert len(evals) == 12 and {r["method"] for r in evals} == methods
    assert fig_6.draw(tmp_path / "f.png", path=tmp_path / "t.csv", eval_path=tmp_path / "e.csv").is_file()
    with pytest.raises(FileNotFoundError, match="no ablation runs"):
        fig_6.collect_runs(tmp_path / "empty")
    # milestones against the core-only rows: the error 0.28 / 0.26 at 2 / 4 against the core's 0.3
    # (90% of the final 0.04 gain first at 4); push falls 0 against 2 (first at 2)
    table = fig_6.milestone_table(tmp_path / "e.csv", keys=("eval_speed_error_mps", "eval_push_falls")).splitlines()
    assert "| global (seeds 0) | eval_speed_error_mps | 0.3 | 0.26 | 4 |" in table
    assert "| local (seeds 0) | eval_push_falls | 2 | 0 | 2 |" in table
    with pytest.raises(FileNotFoundError, match="--collect-runs"):
        fig_6.milestone_table(tmp_path / "absent.csv")


@pytest.mark.parametrize(
    "args, message",
    [
        (["--push-sector", "0.6:2.54", "--push-sector-share", "0.5"], "--push-sector-share needs random pushes"),
        (["--push-mass-scaled"], "--push-mass-scaled needs random pushes"),
        (["--pushes", "0.5", "--push-range", "100:400", "--push-sector", "2.54:0.6", "--push-sector-share", "0.5"],
         "LOW < HIGH"),
        (["--pushes", "0.5", "--push-range", "100:400", "--push-sector", "0.6:2.54", "--push-sector-share", "2"],
         "0 < --push-sector-share <= 1"),
        (["--pushes", "0.5:100:400"], "--pushes RATE:LOW:HIGH is now --pushes RATE --push-range LOW:HIGH"),
        (["--push-sector", "0.6:2.54:0.5"], "--push-sector LOW:HIGH:SHARE is now"),
    ],
)
def test_train_rejects_a_bad_push_sector_and_writes_nothing(cli, tmp_path, args, message):
    r = cli("train", "--method", "global", "--iterations", "1",
            "--run-dir", str(tmp_path / "run"), *args)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "run").exists()


TINY_RUN = dict(method="global", preset="paper", num_envs=4, steps_per_env=6, minibatches_per_iteration=2,
                minibatch_size=8, threads=1, eval_every=0)


def _tiny_chain(tmp_path, monkeypatch) -> dict:
    """A two-stage chain of tiny runs in place of the committed one: a parent with its
    core-only baseline, a child of two seeds fine-tuned from the parent's checkpoint.pt."""
    from research.algos import experiments, policy
    from research.analysis import training

    chain = {"parent": experiments.Experiment({**TINY_RUN, "iterations": 2, "eval_every": 2}, checkpoint="p.pt",
                                              baseline=True),
             "child": experiments.Experiment({**TINY_RUN, "iterations": 1}, parent="parent", seeds=(0, 1),
                                             checkpoint="c.pt")}
    monkeypatch.setattr(experiments, "EXPERIMENTS", chain)
    monkeypatch.setattr(experiments, "CHAIN", tuple(chain))
    monkeypatch.setattr(policy, "CHECKPOINT_DIR", tmp_path / "checkpoints")
    monkeypatch.setattr(training, "EVAL_SECONDS", 0.5)
    monkeypatch.setattr(training, "EVAL_SETTLE_S", 0.2)
    (tmp_path / "checkpoints").mkdir()
    return chain


def test_retrain_runs_the_chain_with_baselines_and_resumes_what_is_there(tmp_path, monkeypatch):
    reproduce = _reproduce()
    from research.algos import experiments

    tiny = TINY_RUN
    chain = _tiny_chain(tmp_path, monkeypatch)
    runs = tmp_path / "runs"
    reproduce.retrain(runs, wandb_mode="disabled")
    assert sorted(p.name for p in runs.iterdir()) == ["child_seed0", "child_seed1", "parent_core_seed0", "parent_seed0"]
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["c.pt", "c_seed1.pt", "p.pt"]
    child = json.loads((runs / "child_seed1" / "config.json").read_text())
    assert child["init_from"] == str(runs / "parent_seed0" / "checkpoint.pt") and child["seed"] == 1
    assert json.loads((runs / "parent_core_seed0" / "config.json").read_text())["core_only"]
    assert [r["iteration"] for r in csv.DictReader((runs / "parent_seed0" / "eval.csv").open())] == ["0", "2"]
    # a second call resumes a run cut short and leaves the finished ones
    cut = runs / "parent_seed0" / "progress.csv"
    finished = (runs / "child_seed0" / "progress.csv").read_text()
    monkeypatch.setitem(chain, "parent", experiments.Experiment({**tiny, "iterations": 3}, checkpoint="p.pt"))
    reproduce.retrain(runs, ["parent", "child"], wandb_mode="disabled")
    assert [r["iteration"] for r in csv.DictReader(cut.open())] == ["1", "2", "3"]
    assert (runs / "child_seed0" / "progress.csv").read_text() == finished
    # a run stopped before its first checkpoint is moved aside and trained anew
    (runs / "child_seed1" / "checkpoint.pt").unlink()
    (runs / "child_seed1" / "progress.csv").unlink()
    reproduce.retrain(runs, ["child"], wandb_mode="disabled")
    assert [r["iteration"] for r in csv.DictReader((runs / "child_seed1" / "progress.csv").open())] == ["1"]
    assert len(list(runs.glob("child_seed1.unsaved-*"))) == 1


def test_retrain_state_carries_a_cut_chain_to_a_new_runs_folder(tmp_path, monkeypatch):
    reproduce = _reproduce()
    import retrain_state

    _tiny_chain(tmp_path, monkeypatch)
    runs, state = tmp_path / "runs", tmp_path / "state"
    reproduce.retrain(runs, ["parent"], wandb_mode="disabled")  # the chain cut after its first stage
    retrain_state.save(runs, state)
    # the parent's checkpoint.pt goes along while its child has not started; wandb stays behind
    assert sorted(p.name for p in state.iterdir()) == ["parent_core_seed0", "parent_seed0"]
    assert (state / "parent_seed0" / "checkpoint.pt").exists() and not (state / "parent_seed0" / "wandb").exists()
    assert not (state / "parent_core_seed0" / "checkpoint.pt").exists()
    assert not (state / "parent_core_seed0" / "policy.pt").exists()  # the baseline's untrained actor
    assert (state / "parent_core_seed0" / "progress.csv").read_bytes() == (
        runs / "parent_core_seed0" / "progress.csv").read_bytes()
    # on another machine: restored, the chain goes on from the child and leaves the finished parent
    fresh = tmp_path / "fresh"
    assert retrain_state.restore(state, fresh) == [fresh / "parent_core_seed0", fresh / "parent_seed0"]
    parent_progress = (fresh / "parent_seed0" / "progress.csv").read_text()
    reproduce.retrain(fresh, wandb_mode="disabled")
    assert (fresh / "parent_seed0" / "progress.csv").read_text() == parent_progress
    assert sorted(p.name for p in fresh.iterdir()) == ["child_seed0", "child_seed1", "parent_core_seed0",
                                                        "parent_seed0"]
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["c.pt", "c_seed1.pt", "p.pt"]
    # the finished chain needs no checkpoint.pt; a restore never overwrites a longer run
    retrain_state.save(fresh, state)
    assert not list(state.glob("*/checkpoint.pt"))
    assert retrain_state.restore(state, fresh) == []
    assert retrain_state.main(["restore", "--from", str(tmp_path / "nowhere"), "--runs", str(fresh)]) == 2
    # a run there of another recipe is refused, not resumed or skipped
    from research.algos import experiments, train

    monkeypatch.setitem(experiments.EXPERIMENTS, "parent", experiments.Experiment(
        {**TINY_RUN, "iterations": 2, "eval_every": 2, "held_speed_fraction": 0.5}, checkpoint="p.pt", baseline=True))
    with pytest.raises(train.RunError, match=r"parent_seed0 was trained with other settings .*env.held_speed_fraction"):
        reproduce.retrain(fresh, wandb_mode="disabled")


def test_reproduce_retrain_writes_fig_6_from_the_whole_chain_only(tmp_path, monkeypatch):
    reproduce = _reproduce()
    import fig_6

    calls = []
    monkeypatch.setattr(reproduce, "retrain", lambda runs, names: calls.append(("retrain", runs, names)))
    monkeypatch.setattr(fig_6, "collect_runs", lambda runs: calls.append(("collect", runs)) or [runs / "t.csv"])
    monkeypatch.setattr(reproduce, "draw_all", lambda out, quick: calls.append(("draw", out)))
    runs = tmp_path / "runs"
    assert reproduce.main(["--retrain", "--runs", str(runs), "--out", str(tmp_path)]) == 0
    assert calls == [("retrain", runs, None), ("collect", runs), ("draw", tmp_path)]
    calls.clear()  # a few experiments only: Fig. 6's committed CSVs stay
    assert reproduce.main(["--retrain", "--runs", str(runs), "--experiments", "local", "--out", str(tmp_path)]) == 0
    assert calls == [("retrain", runs, ["local"]), ("draw", tmp_path)]

    def missing(runs):
        raise FileNotFoundError(f"no ablation runs under {runs}")

    monkeypatch.setattr(fig_6, "collect_runs", missing)
    assert reproduce.main(["--retrain", "--runs", str(runs), "--out", str(tmp_path)]) == 2


def test_a_retrain_resumes_a_run_only_of_its_experiments_recipe(tmp_path):
    from research.algos import experiments
    from research.algos.train import RunError

    reproduce = _reproduce()
    cfg = experiments.config("global_sym_statures", 0, tmp_path)
    run = tmp_path / "run"
    run.mkdir()
    reproduce._check_same_recipe(run, cfg)  # nothing there yet
    there = cfg.to_dict()
    there["env"]["threads"], there["iterations"] = 1, 10  # how it ran and for how long: free
    (run / "config.json").write_text(json.dumps(there))
    reproduce._check_same_recipe(run, cfg)
    there["env"]["max_episode_steps"] = 32_000  # another recipe
    (run / "config.json").write_text(json.dumps(there))
    with pytest.raises(RunError, match="env.max_episode_steps"):
        reproduce._check_same_recipe(run, cfg)


def test_a_core_only_run_resumes_in_any_action_space_for_it_collects_the_same(tmp_path):
    from research.algos import experiments
    from research.algos.train import RunError, read_progress, resolve, train

    reproduce = _reproduce()
    core = experiments.config("global_sym_explore", 0, tmp_path, core_only=True)
    assert core.bounds.fast_ahead_m is None  # step-length
    run = tmp_path / "run"
    run.mkdir()
    there = core.to_dict()
    there["bounds"]["fast_ahead_m"] = 0.01  # step-length-capped
    (run / "config.json").write_text(json.dumps(there))
    reproduce._check_same_recipe(run, core)
    (run / "config.json").write_text(json.dumps({**there, "core_only": False}))
    with pytest.raises(RunError, match="bounds.fast_ahead_m"):  # a learning run's space is its recipe
        reproduce._check_same_recipe(run, experiments.config("global_sym_explore", 0, tmp_path))
    tiny = dict(iterations=1, num_envs=4, steps_per_env=8, minibatches_per_iteration=2, minibatch_size=8, threads=1,
                target_speed_range_mps=(1.25, 1.3), core_only=True)  # commands where the cap acts
    rows = []
    for space in ("step-length", "step-length-capped"):
        train(resolve("global", action_space=space, **tiny), tmp_path / space, progress=False)
        rows.append(read_progress(tmp_path / space / "progress.csv"))
    keys = ("mean_step_reward", "reward_speed_tracking", "mean_speed_error_mps")
    assert [[r[k] for k in keys] for r in rows[0]] == [[r[k] for k in keys] for r in rows[1]]

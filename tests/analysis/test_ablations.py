"""Ablations: arms of runs measured alike, tidy rows, per-arm summaries, clear errors."""

import functools

import pytest

from research.algos.train import resolve, train
from research.analysis import ablations
from research.analysis.ablations import AblationError, read_rows, run_ablation, summarize, write_rows
from tests.algos.test_train import TINY


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs") / "local"
    train(resolve("local", iterations=1, seed=4, **TINY), d, progress=False)
    return d


@pytest.mark.slow  # walks and pushes every arm's policy (33 s); the bad-arm and table tests stay in the default tier
def test_an_ablation_measures_every_run_and_writes_tidy_rows(local_run, tmp_path, monkeypatch):
    two_directions = {k: ablations.PUSH_DIRECTIONS[k] for k in ("forward", "rearward")}  # of the four
    for name, value in (("WALK_S", 6.0), ("WALK_SEEDS", 2), ("PUSH_SEEDS", 1), ("PUSH_AFTER_S", 0.2),
                        ("PUSH_DIRECTIONS", two_directions), ("Push", functools.partial(ablations.Push, start_s=2.0))):
        monkeypatch.setattr(ablations, name, value)  # the push after 2 s of walking, not 6
    rows = run_ablation("local-vs-global", {"local": [local_run]}, progress=False)
    metrics = {r["metric"]: r["value"] for r in rows}
    assert {"iterations", "env_steps", "milestone_iteration", "walk_falls", "walk_speed_mps", "push_survived",
            "push_forward_survived", "footstep_decisions"} <= set(metrics)
    assert metrics["iterations"] == 1 and 0 <= metrics["push_survived"] <= 2
    assert metrics["push_survived"] == metrics["push_forward_survived"] + metrics["push_rearward_survived"]
    assert "push_left_survived" not in metrics  # one metric per direction pushed
    assert all(r["arm"] == "local" and r["seed"] == 4 for r in rows)
    path = write_rows(tmp_path / "a.csv", rows)
    back = read_rows(path)
    assert [r["metric"] for r in back] == [r["metric"] for r in rows]
    two = back + [{**r, "seed": 5, "value": r["value"] + 2} for r in back]
    s = summarize(two)["local"]
    assert s["seeds"] == [4, 5]
    assert s["iterations"] == {"mean": 2.0, "min": 1.0, "max": 3.0}


def test_bad_arms_are_clear_errors(cli, local_run, tmp_path):
    with pytest.raises(AblationError, match="no policy at iteration 7"):
        run_ablation("statures", {"a": [local_run]}, iteration=7, progress=False)
    with pytest.raises(AblationError, match="not a training run"):
        run_ablation("statures", {"a": [tmp_path]}, progress=False)
    r = cli("ablate", "statures", "--arm", "nodirs", "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 2 and "expected NAME=RUN_DIR" in r.stderr and "Traceback" not in r.stderr
    r = cli("ablate", "statures", "--arm", f"a={tmp_path / 'none'}", "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 2 and "not a training run" in r.stderr
    assert not (tmp_path / "x.csv").exists()


def test_the_ablation_table_renders_between_its_markers(tmp_path):
    import sys

    sys.path.insert(0, str(ablations.Path(__file__).resolve().parents[2] / "paper_figures"))
    import ablation_table

    rows = [{"ablation": "statures", "arm": arm, "seed": s, "run_dir": "r", "iteration": 150, "metric": m, "value": v}
            for arm, base in (("1.8m", 0.0), ("mixed", 1.0)) for s in (0, 1, 2)
            for m, v in (("walk_falls", base + s), ("walk_speed_mps", 0.95 + 0.01 * s))]
    write_rows(tmp_path / "ablation_statures.csv", rows)
    doc = tmp_path / "doc.md"
    doc.write_text("intro\n<!-- table:statures -->\nold\n<!-- end -->\nafter\n")
    ablation_table.render(doc, tmp_path)
    text = doc.read_text()
    assert text.startswith("intro\n<!-- table:statures -->\n| metric | 1.8m (seeds 0, 1, 2) | mixed (seeds 0, 1, 2) |")
    assert "| falls, 10 × 60 s at 1.8 m | 1 [0–2] | 2 [1–3] |" in text
    assert "| speed (m/s) | 0.960 [0.950–0.970] | 0.960 [0.950–0.970] |" in text
    assert "old" not in text and text.endswith("<!-- end -->\nafter\n")

"""gpg-train smoke run and resume, gpg-eval output contract, clear errors for bad input."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gpg_core.cli import card as card_cli
from gpg_core.cli import eval as eval_cli
from gpg_core.cli import train as train_cli
from gpg_core.policy_folder import load_policy
from gpg_core.scenario import Scenario, save_scenario

SHIPPED_SI = Path(__file__).resolve().parents[1] / "policies" / "single_integrator"

REPO = Path(__file__).resolve().parents[1]


def test_gpg_train_smoke_run_and_resume(tmp_path):
    out = tmp_path / "trained"
    args = ["--robots", "3", "--dynamics", "single_integrator", "--time-budget", "60", "--out", str(out),
            "--episodes", "8", "--repeats", "4", "--episode-steps", "10", "--threads", "1", "--max-iterations", "2",
            "--quiet"]
    assert train_cli.main(args) == 0
    policy = load_policy(out)
    assert policy.config.dynamics.kind == "single_integrator"
    assert policy.training["iterations"] == 2
    # the folder deploys what it was trained with: the shipped assignment and the final approach
    assert policy.config.observation.goal_selection == policy.training["goal_selection"] == "assigned"
    assert policy.config.dock_radius == policy.training["dock_radius"] == 0.25
    assert policy.training["assignment"] == policy.config.assignment.to_dict()  # the protocol the rollouts ran
    assert card_cli.main([str(out)]) == 0
    card = (out / "MODEL_CARD.md").read_text()
    assert "| goal selection | assigned | assigned |" in card and "| final approach radius m | 0.25 | 0.25 |" in card
    assert (out / "checkpoint.pt").is_file() and (out / "training_log.csv").is_file()
    assert train_cli.main(args[:-3] + ["--max-iterations", "3", "--resume", "--quiet"]) == 0
    assert load_policy(out).training["iterations"] == 3
    rows = (out / "training_log.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 3  # header + one row per iteration, across the resume


def test_gpg_train_refuses_a_negative_thread_count_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit):
        train_cli.main(["--robots", "3", "--out", str(tmp_path / "x"), "--threads", "-1"])
    assert "--threads must be >= 1" in capsys.readouterr().err.strip().splitlines()[-1]


def test_gpg_eval_writes_the_contract(tmp_path, random_policy_folder, small_scenario):
    scenario_file = save_scenario(small_scenario, tmp_path / "ring.yaml")
    out = tmp_path / "eval"
    assert eval_cli.main(["--policy", str(random_policy_folder), "--scenario", str(scenario_file),
                          "--out", str(out), "--max-time", "3"]) == 0
    folder = out / small_scenario.name
    with np.load(folder / "trajectory.npz") as data:
        t, positions, goals = data["t"], data["positions"], data["goals"]
    n = small_scenario.num_robots
    assert t[0] == 0.0 and np.allclose(np.diff(t), 0.1)
    assert positions.shape == (len(t), n, 2) and goals.shape == (n, 2)
    assert np.array_equal(positions[0], small_scenario.starts)
    metrics = json.loads((folder / "metrics.json").read_text())
    for key in ("final_coverage", "time_to_cover_all_s", "capt_makespan_s", "time_ratio", "collisions",
                "obstacle_hits", "min_separation_m", "mean_path_length_m"):
        assert key in metrics
    assert metrics["collisions"] == 0  # the shield is on by default
    assert (out / "summary.md").is_file() and (out / "time_to_goals.png").is_file()


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, cwd=REPO, timeout=120)


@pytest.mark.parametrize(
    "content, message",
    [
        ({"starts": [[0, 0], [1, 0]], "goals": []}, "'goals' is empty"),
        ({"starts": [[0, 0], [1, float("nan")]], "goals": [[0, 1], [1, 1]]}, "'starts' row 1 is not finite"),
        ({"starts": [[0, 0], [0.1, 0]], "goals": [[0, 1], [1, 1]]}, "starts 0 and 1 are 0.100 m apart"),
        ({"starts": [[0, 0, 0]], "goals": [[0, 1]]}, "'starts' has shape [1, 3]"),
        ({"goals": [[0, 1]]}, "missing 'starts'"),
        ({"starts": [[0, 0], [1, 0]], "goals": [[0, 1], [1, 1]], "obstacle": [[5, 5, 1]]},
         "unknown key 'obstacle' (did you mean 'obstacles'?)"),
        ({"starts": [[0, 0], [1, 0]], "goals": [[0, 1], [0, 1]]}, "goals 0 and 1 are 0.000 m apart"),
        ({"starts": [[0, 0], [1, 0]], "goals": [[0, 3], [1, 3]], "obstacles": [[1, 3.2, 0.5]]},
         "goal 1 of goals lies inside obstacle 0"),
        ({"starts": [[0, 0], [1, 0]], "goals": [[0, 1], [1, 1]], "goal_changes": [{"t": 5, "goal": [[0, 2]]}]},
         "goal_changes[0] must be a mapping with 't' (s) and 'goals'"),
        ({"starts": [[0, 0], [1, 0]], "goals": [[0, 1], [1, 1]],
          "goal_changes": [{"t": 5, "goals": [[0, 2], [1, 2]], "when": 3}]}, "goal_changes[0]: unknown key 'when'"),
    ],
)
def test_bad_scenario_files_give_one_clear_line(tmp_path, random_policy_folder, content, message):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(content))
    result = run_cli("gpg_core.cli.eval", "--policy", str(random_policy_folder), "--scenario", str(path), "--out", str(tmp_path / "o"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert lines[0].startswith("gpg-eval: error: ") and message in lines[0]


def _spoil_description(folder, change):
    path = folder / "policy.json"
    description = json.loads(path.read_text())
    change(description)
    path.write_text(json.dumps(description))


def _truncate_weights(folder):
    path = folder / "weights.npz"
    path.write_bytes(path.read_bytes()[:200])


def _nan_weights(folder):
    with np.load(folder / "weights.npz") as data:
        arrays = {key: data[key] for key in data.files}
    arrays["layer0_taps"] = arrays["layer0_taps"].copy()
    arrays["layer0_taps"][0, 0, 0] = np.nan
    np.savez(folder / "weights.npz", **arrays)


@pytest.mark.parametrize(
    "spoil, message",
    [
        (_truncate_weights, "weights.npz: cannot read the weights (BadZipFile"),
        (_nan_weights, "weights.npz: layer0_taps holds values that are not finite"),
        (lambda f: _spoil_description(f, lambda d: d.update(v_max=0)), "v_max is 0, expected a number > 0"),
        (lambda f: _spoil_description(f, lambda d: d.update(dt=-0.1)), "dt is -0.1, expected a number > 0"),
        (lambda f: _spoil_description(f, lambda d: d.update(v_maxx=2.0)),
         "unknown key 'v_maxx' (did you mean 'v_max'?)"),
        (lambda f: _spoil_description(f, lambda d: d.update(training={"dynamics": "single_integrator"},
                                                             dynamics="double_integrator")),
         "dynamics is 'double_integrator', but these weights were trained for 'single_integrator'"),
        (lambda f: _spoil_description(f, lambda d: d["filter"].update(widths=[18, 64, 2])),
         "the weights have widths"),
    ],
)
def test_bad_policy_folders_give_one_clear_line(tmp_path, random_policy_folder, small_scenario, spoil, message):
    spoil(random_policy_folder)
    scenario_file = save_scenario(small_scenario, tmp_path / "ring.json")
    result = run_cli("gpg_core.cli.eval", "--policy", str(random_policy_folder), "--scenario", str(scenario_file),
                     "--out", str(tmp_path / "o"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gpg-eval: error: ") and message in lines[0], lines


def test_missing_policy_folder_is_a_clear_error(tmp_path, small_scenario):
    scenario_file = save_scenario(small_scenario, tmp_path / "ring.json")
    result = run_cli("gpg_core.cli.eval", "--policy", str(tmp_path / "nope"), "--scenario", str(scenario_file), "--out", str(tmp_path / "o"))
    assert result.returncode == 2
    assert result.stderr.strip() == f"gpg-eval: error: {tmp_path / 'nope'}: no such policy folder"


def test_resume_with_other_settings_is_a_clear_error(tmp_path, capsys):
    out = tmp_path / "trained"
    base = ["--robots", "3", "--time-budget", "60", "--out", str(out), "--episodes", "4", "--repeats", "2",
            "--episode-steps", "5", "--max-iterations", "1", "--quiet"]
    assert train_cli.main(base) == 0
    assert train_cli.main(base + ["--hidden", "7", "--resume"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and error[0].startswith("gpg-train: error: ") and "does not match" in error[0]
    assert train_cli.main(base + ["--exchange", "delayed", "--resume"]) == 2  # same shapes, other filter
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "trained with --exchange exact, this run has --exchange delayed" in error[0]


def test_the_shield_protects_the_scenario_robot_radius(tmp_path, random_policy_folder):
    from gpg_core.evaluation import evaluate
    from gpg_core.formations import formation_scenario

    scenario = formation_scenario("grid", 16, "F1", robot_radius=0.2, start_spacing=0.5)
    run = evaluate(load_policy(random_policy_folder), scenario, max_time=4.0)
    assert run.metrics["collisions"] == 0 and run.metrics["min_separation_m"] >= 0.4


def test_a_training_run_stopped_by_sigint_keeps_its_work_and_resumes(tmp_path):
    import signal
    import time

    out = tmp_path / "interrupted"
    args = [sys.executable, "-m", "gpg_core.cli.train", "--robots", "3", "--time-budget", "120", "--out", str(out),
            "--episodes", "8", "--repeats", "4", "--episode-steps", "20", "--quiet"]
    process = subprocess.Popen(args, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = out / "training_log.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not log.exists() or len(log.read_text().splitlines()) < 3):
        time.sleep(0.2)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 0, stderr
    assert "stopped early by a signal" in stdout
    done = load_policy(out).training["iterations"]
    assert done >= 2 and (out / "checkpoint.pt").is_file()
    assert train_cli.main(args[3:] + ["--max-iterations", str(done + 1), "--resume"]) == 0
    assert load_policy(out).training["iterations"] == done + 1


def test_the_hand_written_controller_covers_a_formation_through_the_same_pipeline(tmp_path, small_scenario):
    scenario_file = save_scenario(small_scenario, tmp_path / "ring.yaml")
    out = tmp_path / "hand"
    assert eval_cli.main(["--policy", str(SHIPPED_SI), "--controller", "straight", "--scenario",
                          str(scenario_file), "--out", str(out), "--max-time", "20", "--no-plots"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "straight"
    assert summary["totals"]["all_covered"] == 1 and summary["totals"]["collisions"] == 0


def test_the_hand_written_controller_refuses_message_faults_in_one_line(tmp_path, small_scenario, capsys):
    scenario_file = save_scenario(small_scenario, tmp_path / "ring.yaml")
    with pytest.raises(SystemExit):
        eval_cli.main(["--policy", str(SHIPPED_SI), "--controller", "straight", "--scenario",
                       str(scenario_file), "--out", str(tmp_path / "x"), "--loss", "0.3"])
    error = capsys.readouterr().err.strip().splitlines()
    assert "--controller straight" in error[-1] and "--loss" in error[-1]


def test_gpg_eval_says_when_robots_start_in_groups_out_of_range_of_each_other(tmp_path, capsys):
    """Two triples of robots 20 m apart (communication radius 3 m) trade goals only within each triple until
    they meet: gpg-eval says so in one line, with the groups' sizes, and runs; the triples side by side draw
    no note."""
    triple = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    goals = np.array([[float(i), 2.0] for i in range(6)])
    for gap, noted in ((20.0, True), (1.0, False)):
        starts = np.concatenate([triple, triple + [2.0 + gap, 0.0]])
        scenario = save_scenario(Scenario(name=f"apart-{gap:g}", starts=starts, goals=goals),
                                 tmp_path / f"apart{gap:g}.json")
        assert eval_cli.main(["--policy", str(SHIPPED_SI), "--scenario", str(scenario), "--out",
                              str(tmp_path / f"o{gap:g}"), "--max-time", "1", "--no-plots"]) == 0
        notes = [line for line in capsys.readouterr().err.splitlines() if "out of communication range" in line]
        assert len(notes) == int(noted)
        if noted:
            assert notes[0].startswith("gpg-eval: note: apart-20: the robots start in 2 groups out of "
                                       "communication range of each other (3, 3 robots)")


def test_gpg_eval_refuses_a_swarm_whose_tables_cannot_fit_in_memory_before_any_work(tmp_path, monkeypatch, capsys):
    """100,000 robots printed nothing for 25 s and grew to 2 GB on their way to needing 820: the tables' N^2
    memory is weighed against the machine's before the run starts (here a machine of 100 MB)."""
    from gpg_core.assignment import notes

    monkeypatch.setattr(notes, "available_memory_bytes", lambda: 100_000_000)
    grid = np.stack(np.meshgrid(np.arange(40.0), np.arange(30.0)), -1).reshape(-1, 2)  # 1200 robots: 118 MB
    scenario_file = save_scenario(Scenario("grid-1200", grid, grid + 0.5), tmp_path / "grid.json")
    code = eval_cli.main(["--policy", str(SHIPPED_SI), "--scenario", str(scenario_file), "--out", str(tmp_path / "o")])
    assert code == 2 and not (tmp_path / "o").exists()
    assert capsys.readouterr().err.strip() == (
        "gpg-eval: error: grid-1200: 1200 robots need about 0.1 GB for the assignment's tables (every robot keeps "
        "all 1200: N^2 entries), and this machine has 0.1 GB available; run fewer robots")
    assert "about 0.3 GB together" in notes.large_swarm_note(load_policy(SHIPPED_SI).config, 2000)


def test_a_yaml_scenario_with_a_syntax_error_names_the_line(tmp_path, random_policy_folder):
    path = tmp_path / "bad.yaml"
    path.write_text("name: x\nstarts: [[0, 0], [1, 0]\ngoals: [[0, 1], [1, 1]]\n")  # a bracket left open on line 2
    result = run_cli("gpg_core.cli.eval", "--policy", str(random_policy_folder), "--scenario", str(path), "--out",
                     str(tmp_path / "o"))
    assert result.returncode == 2 and result.stderr.strip() == (
        f"gpg-eval: error: {path}: not valid YAML (line 3, column 1: expected ',' or ']', but got '<scalar>')")

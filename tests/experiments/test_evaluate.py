"""``cropnav evaluate``: a driver, a committed agent and a user's policy run on their standard
protocols and pair with reference results that ``cropnav experiment --reference-out`` wrote
(temporary ones here: 2 seeds, short runs); mismatched references and bad arguments are refused
with exit code 2."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import shutil
import sys
from pathlib import Path

import pytest

from cropnav_gym.cli import EXIT_USAGE, main
from cropnav_gym.errors import UsageError
from cropnav_gym.experiments.evaluate import STANDARD_FIRST_SEED, evaluate, standard_seeds
from cropnav_gym.experiments.protocols import learned_protocols, suite_protocols
from cropnav_gym.experiments.references import (
    ReferenceError,
    check_suite,
    read_references,
    write_references,
)
from cropnav_gym.experiments.report import PRIMARY_METRIC
from cropnav_gym.experiments.runner import Task, run_tasks

REPO = Path(__file__).resolve().parents[2]
STEPS = 60  # [steps] 6 s of each run: the pairing is under test, not the drivers
SEEDS = 2
ROW_FOLLOWER = REPO / "agents" / "ppo_row_follow"

POLICY = '''
import numpy as np

RESETS = []


class Creep:
    """Both wheels slowly forward, whatever it sees."""

    def reset(self, info):
        RESETS.append(float(info["path_length"]))

    def predict(self, observation):
        return np.array([0.2, 0.2], dtype=np.float32), None


def make():
    return Creep()


def broken():
    return object()
'''


@pytest.fixture(scope="module")
def references(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Reference results of the paper's stack on Table I's two missions and of the committed
    row follower and the stack's on the lanes, written as ``cropnav experiment
    --reference-out`` writes them (without its figures, which take longer than the runs)."""
    folder = tmp_path_factory.mktemp("references")
    seeds = standard_seeds(SEEDS)
    suites = {
        "paper": [p for p in suite_protocols("paper") if p.name in ("cropnav", "long_path")],
        "learned": [p for p in learned_protocols(REPO / "agents") if p.name.startswith("lanes/")],
    }
    for suite, protocols in suites.items():
        runs = run_tasks(
            [Task(p, seed, STEPS) for p in protocols for seed in seeds], workers=1, progress=False
        )
        by_protocol = {p.name: [r for r in runs if r["protocol"] == p.name] for p in protocols}
        write_references(suite, protocols, by_protocol, seeds, STEPS, folder)
    return folder


@pytest.fixture
def policy_file(tmp_path: Path) -> Path:
    path = tmp_path / "my_policy.py"
    path.write_text(POLICY)
    return path


def _copy(references: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "copy"
    shutil.copytree(references, copy)
    return copy


def _evaluate(driver: str, references: Path, out: Path, **kwargs):
    return evaluate(
        driver,
        out,
        seeds=standard_seeds(SEEDS),
        max_steps=STEPS,
        references=references,
        workers=1,
        progress=False,
        **kwargs,
    )


def test_the_references_hold_the_protocol_env_seeds_and_runs(references: Path) -> None:
    names = sorted(p.name for p in references.glob("*.json"))
    assert names == [
        "learned__lanes__oracle-row-follow.json",  # a reference the evaluated agent is shown beside
        "learned__lanes__ppo_row_follow.json",
        "learned__lanes__row-follower.json",
        "paper__cropnav.json",
        "paper__long_path.json",
    ]
    record = json.loads((references / "paper__cropnav.json").read_text())
    assert record["env"]["env_id"] == "CropNav-Serpentine-v0" and record["env"]["version"] == 0
    assert record["seeds"] == [STANDARD_FIRST_SEED, STANDARD_FIRST_SEED + 1]
    assert [run["seed"] for run in record["runs"]] == record["seeds"]
    assert all(run["steps"] == STEPS and "trajectory" not in run for run in record["runs"])
    assert record["max_steps"] == STEPS and record["mission"] == "serpentine"
    assert record["provenance"]["versions"]["numpy"] and record["provenance"]["date"]
    assert len(record["driver_digest"]) == 64


def test_the_stack_pairs_with_the_references_and_reproduces_them(
    references: Path, tmp_path: Path
) -> None:
    result = _evaluate("cropnav", references, tmp_path / "out")
    assert [p.name for p in result.protocols] == ["serpentine/evaluated", "long_path/evaluated"]
    saved = json.loads((tmp_path / "out" / "results.json").read_text())
    assert saved["seeds"] == [STANDARD_FIRST_SEED, STANDARD_FIRST_SEED + 1]
    assert saved["suite"] == "paper" and saved["task"] is None
    assert saved["protocols"][0]["env"]["reset_digest"]
    assert saved["provenance"]["versions"]["gymnasium"] and "machine" in saved["provenance"]
    reference = json.loads((references / "paper__cropnav.json").read_text())
    assert saved["driver_digest"] == reference["driver_digest"]
    # the same driver on the same seeds: the reference's episodes again, a zero difference
    mine = [r for r in saved["runs"] if r["protocol"] == "serpentine/evaluated"]
    for run, theirs in zip(mine, reference["runs"], strict=True):
        assert (run["seed"], run["distance_m"], run["contacts"]) == (
            theirs["seed"],
            theirs["distance_m"],
            theirs["contacts"],
        )
    per_km = result.comparisons[0].differences[0]
    assert per_km.seeds == SEEDS and per_km.difference == 0.0
    table = (tmp_path / "out" / "table.md").read_text()
    assert "## serpentine" in table and "## long_path" in table
    row = "| serpentine: cropnav (evaluated) | CropNav w/ recovery | **interventions / km**"
    assert row in table
    assert "n=" in table and "885 (6)" in table  # counts, and the paper's figure beside


def test_a_committed_agent_runs_its_tasks_lanes(references: Path, tmp_path: Path) -> None:
    result = _evaluate(f"ppo:{ROW_FOLLOWER}", references, tmp_path / "out")
    (protocol,) = result.protocols
    assert protocol.name == "lanes/evaluated" and protocol.env_id == "CropNav-RowFollow-v0"
    assert protocol.baselines == ("lanes/row-follower",)
    saved = json.loads((tmp_path / "out" / "results.json").read_text())
    assert saved["suite"] == "learned" and saved["task"] == "CropNav-RowFollow-v0"
    reference = json.loads((references / "learned__lanes__ppo_row_follow.json").read_text())
    assert saved["driver_digest"] == reference["driver_digest"]
    assert [r["distance_m"] for r in saved["runs"]] == [r["distance_m"] for r in reference["runs"]]
    assert result.lanes and result.lanes[0].lanes == SEEDS
    table = result.table
    assert "| row follower | lanes | both completed |" in table
    assert "lanes: CropNav stack as a row follower" in table
    assert "lanes: privileged oracle" in table  # the task's headroom, shown beside, not run


def test_a_policy_file_drives_table_i_missions_through_the_cli(
    references: Path, policy_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "out"
    limits = ["--seeds", str(SEEDS), "--max-steps", str(STEPS), "--workers", "1"]
    where = ["--references", str(references), "--out", str(out)]
    code = main(["-q", "evaluate", f"{policy_file}:make", *limits, *where])
    assert code == 0
    assert "| serpentine: " in capsys.readouterr().out
    saved = json.loads((out / "results.json").read_text())
    assert saved["driver_name"] == f"policy:{policy_file.resolve()}:make"
    assert saved["driver_digest"] == hashlib.sha256(policy_file.read_bytes()).hexdigest()
    runs = saved["runs"]
    assert len(runs) == 2 * SEEDS and all(r["steps"] == STEPS for r in runs)
    # it drove: slowly forward, every episode reset through the policy's reset(info)
    assert all(r["distance_m"] > 0.1 for r in runs)
    (module,) = [
        m for m in list(sys.modules.values()) if getattr(m, "__file__", None) == str(policy_file)
    ]
    assert len(module.RESETS) == 2 * SEEDS
    per_km = saved["comparisons"][0]["differences"][0]
    assert per_km["metric"] == PRIMARY_METRIC and per_km["seeds"] == SEEDS


def test_a_policy_module_from_the_working_directory_on_other_seeds(
    references: Path, policy_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(policy_file.parent)
    # two seeds from the references' second one: pairs on the one they hold
    result = evaluate(
        "my_policy:make",
        tmp_path / "out",
        seeds=standard_seeds(SEEDS, STANDARD_FIRST_SEED + 1),
        every_seed=False,
        max_steps=STEPS,
        references=references,
        workers=1,
        progress=False,
    )
    assert result.comparisons[0].seeds == (STANDARD_FIRST_SEED + 1,)
    assert len(result.runs) == 2 * SEEDS  # it ran every seed asked for


def test_a_policy_for_a_learning_task_runs_that_tasks_protocol(
    references: Path, policy_file: Path, tmp_path: Path
) -> None:
    result = _evaluate(
        f"{policy_file}:make", references, tmp_path / "out", task="CropNav-RowFollow-v0"
    )
    (protocol,) = result.protocols
    assert protocol.env_id == "CropNav-RowFollow-v0" and protocol.lane
    assert protocol.baselines == ("lanes/row-follower",)
    # the task's own observation, not the committed agent's carried one
    committed = json.loads((references / "learned__lanes__ppo_row_follow.json").read_text())
    assert "observation" in committed["env_kwargs"]
    assert not {"n_beams", "history", "scan_range", "observation"} & set(protocol.env_kwargs)
    assert result.comparisons[0].baseline == "lanes/row-follower"
    assert len(result.runs) == SEEDS


def _refused(args: list[str], capsys: pytest.CaptureFixture) -> str:
    assert main(args) == EXIT_USAGE
    error = capsys.readouterr().err.strip()
    assert error.startswith("cropnav evaluate: error:") and "\n" not in error
    return error


def _args(references: Path, *more: str) -> list[str]:
    limits = ["--seeds", str(SEEDS), "--max-steps", str(STEPS)]
    return ["evaluate", "cropnav", *limits, "--references", str(references), *more]


def test_references_of_another_env_are_refused(
    references: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    copy = _copy(references, tmp_path)
    path = copy / "paper__cropnav.json"
    record = json.loads(path.read_text())
    record["env"]["reset_digest"] = "0" * 64  # the env's streams have changed since
    path.write_text(json.dumps(record))
    error = _refused(_args(copy), capsys)
    assert "paper__cropnav.json: made on another version of CropNav-Serpentine-v0" in error
    record["env"]["version"] = 1
    path.write_text(json.dumps(record))
    assert "made on CropNav-Serpentine-v0 version 1" in _refused(_args(copy), capsys)


def test_seeds_the_references_do_not_hold_are_refused(
    references: Path, capsys: pytest.CaptureFixture
) -> None:
    error = _refused(_args(references, "--seeds", str(SEEDS + 1)), capsys)
    assert f"holds {SEEDS} seeds" in error and "1 missing" in error
    error = _refused(_args(references, "--first-seed", "1500000"), capsys)
    assert "are not all among them" in error
    # another step limit is another protocol
    assert "give the same limit" in _refused(_args(references, "--max-steps", "30"), capsys)


def test_no_reference_yet_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    error = _refused(_args(tmp_path), capsys)
    assert "no reference results of the paper suite" in error and "--reference-out" in error
    with pytest.raises(ReferenceError, match="no reference results of the learned suite"):
        read_references(tmp_path, "learned")


def test_a_missing_baseline_reference_is_refused(
    references: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    copy = _copy(references, tmp_path)
    (copy / "paper__long_path.json").unlink()
    assert "protocol 'long_path'" in _refused(_args(copy), capsys)


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["evaluate", "nonsense"], "DRIVER: unknown 'nonsense'"),
        (["evaluate", "cropnav", "--seeds", "0"], "--seeds"),
        (["evaluate", "cropnav", "--seeds", "101"], "--seeds: the standard evaluation seeds"),
        (["evaluate", "cropnav", "--first-seed", "5"], "outside the eval split"),
        (["evaluate", "cropnav", "--engine", "spark"], "--engine"),
        (["evaluate", "cropnav", "--task", "CropNav-RowFollow-v0"], "--task: cropnav drives"),
        (["evaluate", "ppo:nowhere"], "no trained agent at nowhere"),
        (
            ["evaluate", f"ppo:{ROW_FOLLOWER}", "--task", "CropNav-Assist-v0"],
            "was trained on CropNav-RowFollow-v0",
        ),
    ],
)
def test_bad_arguments_exit_2_naming_what_was_wrong(
    args: list[str], named: str, capsys: pytest.CaptureFixture
) -> None:
    assert main(args) == EXIT_USAGE
    error = capsys.readouterr().err
    assert named in error and error.count("\n") == 1


def test_a_policy_that_does_not_load_is_refused_before_any_run(
    references: Path, policy_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "out"
    base = ["--seeds", str(SEEDS), "--max-steps", str(STEPS), "--references", str(references)]
    base += ["--out", str(out)]
    missing = _refused(["evaluate", str(tmp_path / "gone.py:make"), *base], capsys)
    assert "policy: no file" in missing
    broken = _refused(["evaluate", f"{policy_file}:broken", *base], capsys)
    assert "returned an 'object', which has no predict(observation)" in broken
    absent = _refused(["evaluate", f"{policy_file}:nothing", *base], capsys)
    assert "has no callable 'nothing'" in absent
    assert not out.exists()


def test_the_experiment_writes_its_runs_as_references(tmp_path: Path) -> None:
    folder = tmp_path / "references"
    argv = ["-q", "experiment", "paper", "--only", "cropnav", "--seeds", "1", "--max-steps"]
    argv += ["20", "--no-video", "--workers", "1", "--out", str(tmp_path / "paper")]
    assert main([*argv, "--reference-out", str(folder)]) == 0
    (reference,) = read_references(folder, "paper")
    assert reference.path.name == "paper__cropnav.json"
    assert reference.seeds == (STANDARD_FIRST_SEED,) and reference.max_steps == 20
    runs = json.loads((tmp_path / "paper" / "runs.json").read_text())["runs"]
    assert reference.runs[0]["distance_m"] == runs[0]["distance_m"]


def test_references_are_of_the_paper_and_learned_suites() -> None:
    check_suite("paper")
    with pytest.raises(UsageError, match=r"--reference-out: .* not 'stress'"):
        check_suite("stress")


@pytest.mark.skipif(importlib.util.find_spec("ray") is not None, reason="ray is installed")
def test_engine_ray_without_the_extra_is_one_line(capsys: pytest.CaptureFixture) -> None:
    assert main(["evaluate", "cropnav", "--engine", "ray"]) == EXIT_USAGE
    assert "--engine ray needs the ray extra" in capsys.readouterr().err

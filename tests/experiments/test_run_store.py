"""A suite stores each run as it ends and, run again into the same folder, reuses the runs whose
protocol still behaves the same: an interrupted suite resumes, a changed one reruns."""

from __future__ import annotations

import dataclasses
import json

import pytest

from cropnav_gym.experiments import experiment, references
from cropnav_gym.experiments.experiment import Settings, run_experiment
from cropnav_gym.experiments.run_store import RUNS, behaviour_digest
from cropnav_gym.experiments.runner import run_tasks as real_run_tasks

SETTINGS = Settings(
    seeds=(1_000_000, 1_000_001), max_steps=20, video=False, workers=1, only=("cropnav",)
)


class Counting:
    """run_tasks that counts the tasks it is given and can stop after ``fail_after`` runs."""

    def __init__(self, fail_after: int | None = None) -> None:
        self.ran: list[tuple[str, int]] = []
        self.fail_after = fail_after

    def __call__(self, tasks, *args, on_result=None, **kwargs):
        def hook(record):
            on_result(record)
            self.ran.append((record["protocol"], record["seed"]))
            if self.fail_after is not None and len(self.ran) >= self.fail_after:
                raise KeyboardInterrupt  # the suite killed mid-way

        return real_run_tasks(tasks, *args, on_result=hook, **kwargs)


def test_a_second_run_reuses_every_stored_run_and_writes_the_same_tables(tmp_path, monkeypatch):
    first = run_experiment(SETTINGS, tmp_path)
    stored = sorted(p.name for p in (tmp_path / RUNS / "cropnav").iterdir())
    assert stored == ["1000000.json", "1000001.json"]
    counting = Counting()
    monkeypatch.setattr(experiment, "run_tasks", counting)
    page = tmp_path / "docs" / "paper.md"
    # a checkout that the suite's own outputs would make modified: the page's header says the
    # state before the suite wrote anything
    before = (tmp_path / "table.md").stat().st_mtime_ns
    monkeypatch.setattr(
        references,
        "git_commit",
        lambda: {
            "commit": "0" * 40,
            "modified": (tmp_path / "table.md").stat().st_mtime_ns != before,
        },
    )
    again = run_experiment(dataclasses.replace(SETTINGS, results_page=str(page)), tmp_path)
    assert counting.ran == []
    assert again.runs == first.runs
    assert again.summaries == first.summaries
    # the results page: where the figures came from, then the table as table.md has it
    text = page.read_text()
    assert text.startswith("# Table I")
    for row in (
        "| command |",
        "| commit | `000000000000` |",
        "| machine |",
        "| seeds | 2 per protocol",
    ):
        assert row in text
    table = (tmp_path / "table.md").read_text()
    summary = table[table.index("| protocol |") : table.index("## Every run")].strip()
    assert summary in text


def test_an_interrupted_suite_resumes_with_the_runs_it_had_not_finished(tmp_path, monkeypatch):
    monkeypatch.setattr(experiment, "run_tasks", Counting(fail_after=1))
    with pytest.raises(KeyboardInterrupt):
        run_experiment(SETTINGS, tmp_path)
    assert len(list((tmp_path / RUNS / "cropnav").iterdir())) == 1
    assert not (tmp_path / "table.md").exists()
    resumed = Counting()
    monkeypatch.setattr(experiment, "run_tasks", resumed)
    results = run_experiment(SETTINGS, tmp_path)
    assert len(resumed.ran) == 1
    monkeypatch.setattr(experiment, "run_tasks", real_run_tasks)
    whole = run_experiment(dataclasses.replace(SETTINGS, fresh=True), tmp_path / "whole")
    assert [_without_timing(r) for r in results.runs] == [_without_timing(r) for r in whole.runs]


def _without_timing(record):
    return {k: v for k, v in record.items() if k not in ("steps_per_s", "wall_time_s")}


def test_runs_of_another_behaviour_step_limit_or_damaged_files_run_again(tmp_path, monkeypatch):
    run_experiment(SETTINGS, tmp_path)
    folder = tmp_path / RUNS / "cropnav"
    (folder / "1000000.json").write_text("{not json")
    stored = json.loads((folder / "1000001.json").read_text())
    stored["run"]["behaviour"] = "0" * 64  # as if the driver had changed since it ran
    (folder / "1000001.json").write_text(json.dumps(stored))
    counting = Counting()
    monkeypatch.setattr(experiment, "run_tasks", counting)
    run_experiment(SETTINGS, tmp_path)
    assert sorted(counting.ran) == [("cropnav", 1_000_000), ("cropnav", 1_000_001)]
    counting.ran.clear()
    run_experiment(dataclasses.replace(SETTINGS, max_steps=25), tmp_path)
    assert len(counting.ran) == 2
    counting.ran.clear()
    run_experiment(dataclasses.replace(SETTINGS, max_steps=25, fresh=True), tmp_path)
    assert len(counting.ran) == 2


def test_a_run_digests_what_driving_it_again_digests():
    # the behaviour a run records as it drives is the digest the store checks it against
    from cropnav_gym.experiments.protocols import suite_protocols
    from cropnav_gym.experiments.runner import BEHAVIOUR_STEPS

    named = {p.name: p for p in suite_protocols("paper")}
    from cropnav_gym.experiments.runner import Task, run_task

    record = run_task(Task(named["cropnav"], 1_000_000, max_steps=BEHAVIOUR_STEPS + 20))
    assert record["behaviour"] == behaviour_digest(named["cropnav"], 1_000_000, BEHAVIOUR_STEPS)
    assert behaviour_digest(named["cropnav"], 1_000_001, BEHAVIOUR_STEPS) != record["behaviour"]
    # the ablations drive alike in the headland: the digested steps reach the first row
    gnss_only = behaviour_digest(named["gnss_only"], 1_000_000, BEHAVIOUR_STEPS)
    assert gnss_only != record["behaviour"]


def test_a_suite_adopts_the_runs_of_matching_references_and_reruns_a_changed_one(
    tmp_path, monkeypatch
):
    refs = tmp_path / "refs"
    first = run_experiment(dataclasses.replace(SETTINGS, reference_out=str(refs)), tmp_path / "a")
    (reference,) = refs.glob("paper__*.json")
    counting = Counting()
    monkeypatch.setattr(experiment, "run_tasks", counting)
    adopting = dataclasses.replace(SETTINGS, reuse_references=str(refs))
    again = run_experiment(adopting, tmp_path / "b")
    assert counting.ran == []  # every run came from the references, after one drove again
    assert again.summaries == first.summaries
    # a reference whose protocol now behaves otherwise (here: its digests altered) is rerun
    record = json.loads(reference.read_text())
    for run in record["runs"]:
        run["behaviour"] = "0" * 64
    reference.write_text(json.dumps(record))
    third = run_experiment(adopting, tmp_path / "c")
    assert sorted(counting.ran) == [("cropnav", 1_000_000), ("cropnav", 1_000_001)]
    assert third.summaries == first.summaries
    # a step limit other than the references' adopts nothing
    counting.ran.clear()
    run_experiment(dataclasses.replace(adopting, max_steps=25), tmp_path / "d")
    assert len(counting.ran) == 2

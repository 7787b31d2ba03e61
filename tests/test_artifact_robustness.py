"""Damaged and mismatched files a user hands over, and folders we cannot write: one
ConfigError or one CLI line (exit 2) naming the file, and nothing left half-written.

Agent folders are copies of a committed agent damaged in a temporary folder; a collection
killed part-way is a subprocess that kills itself (``kill -9``) at a point the collector
names (``CROPNAV_DATASET_TEST_STOP``).
"""

from __future__ import annotations

import io
import os
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import minari
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cropnav_gym
from cropnav_gym import fileio
from cropnav_gym.cli import main
from cropnav_gym.config import ConfigError

REPO = Path(__file__).resolve().parents[1]
AGENTS = REPO / "agents"
#: The smallest committed agent: quick to load, many times over.
SOURCE = AGENTS / "ppo_supervisor"
MODEL = (SOURCE / "model.zip").read_bytes()


def _copy_agent(where: Path, source: Path = SOURCE) -> Path:
    folder = where / "agent"
    shutil.copytree(source, folder)
    return folder


def _members(data: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _zip(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buffer.getvalue()


def _replace_member(name: str, data: bytes | None) -> bytes:
    members = _members(MODEL)
    if data is None:
        del members[name]
    else:
        members[name] = data
    return _zip(members)


def _cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cropnav_gym.cli", *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=120,
    )


def _one_line_error(result: subprocess.CompletedProcess[str], *named: str) -> str:
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    (line,) = result.stderr.strip().splitlines()[-1:]
    assert "error:" in line
    for name in named:
        assert name in line, line
    return line


def _refuse_work(monkeypatch, module: str, name: str) -> None:
    """Make the command's long work fail loudly: the output checks must come before it."""

    def work(*args, **kwargs):
        raise AssertionError(f"{name} ran before the outputs were checked")

    monkeypatch.setattr(f"{module}.{name}", work)


# ---- 2. agent folders and model files --------------------------------------------------------

#: name -> how a copied agent folder is damaged; each load is one ConfigError naming the file.
DAMAGES = {
    "model.zip cut short": ("model.zip", lambda f: f.write_bytes(MODEL[: len(MODEL) // 2])),
    "model.zip empty": ("model.zip", lambda f: f.write_bytes(b"")),
    "model.zip random bytes": ("model.zip", lambda f: f.write_bytes(os.urandom(4096))),
    "policy.pth cut short": (
        "model.zip",
        lambda f: f.write_bytes(
            _replace_member("policy.pth", _members(MODEL)["policy.pth"][:5000])
        ),
    ),
    "policy.pth missing": (
        "model.zip",
        lambda f: f.write_bytes(_replace_member("policy.pth", None)),
    ),
    "data missing": ("model.zip", lambda f: f.write_bytes(_replace_member("data", None))),
    "data not JSON": ("model.zip", lambda f: f.write_bytes(_replace_member("data", b"{oops"))),
    # without state.json (an agent from elsewhere), the model's spaces tell the tasks apart
    "config.yml of another task": (
        "model.zip",
        lambda f: (
            shutil.copy(AGENTS / "ppo_assist" / "config.yml", f.parent / "config.yml"),
            (f.parent / "state.json").unlink(),
        ),
    ),
    "config.yml of another task, beside state.json": (
        "config.yml",
        lambda f: shutil.copy(AGENTS / "ppo_assist" / "config.yml", f.parent / "config.yml"),
    ),
    "config.yml not YAML": ("config.yml", lambda f: f.write_text("a: [1,\n")),
    "config.yml not UTF-8": ("config.yml", lambda f: f.write_bytes(b"\xff\xfe\x00")),
    "config.yml a list": ("config.yml", lambda f: f.write_text("- CropNav-Supervisor-v0\n")),
    "config.yml recipe a list": (
        "config.yml",
        lambda f: f.write_text("CropNav-Supervisor-v0: [1]\n"),
    ),
    "config.yml env_kwargs a list": (
        "config.yml",
        lambda f: f.write_text("CropNav-Supervisor-v0:\n  env_kwargs: [1, 2]\n"),
    ),
    "config.yml unknown env kwarg": (
        "config.yml",
        lambda f: f.write_text("CropNav-Supervisor-v0:\n  env_kwargs: {bogus: 1}\n"),
    ),
    "config.yml unregistered id": ("config.yml", lambda f: f.write_text("CropNav-Nope-v0: {}\n")),
    "config.yml missing": ("config.yml", lambda f: f.unlink()),
    "state.json of another run": (
        "config.yml",
        lambda f: (f.parent / "state.json").write_text('{"env_id": "CropNav-Assist-v0"}'),
    ),
}


@pytest.mark.parametrize("damage", DAMAGES, ids=list(DAMAGES))
def test_a_damaged_agent_folder_is_one_config_error_naming_the_file(tmp_path, damage):
    named, corrupt = DAMAGES[damage]
    folder = _copy_agent(tmp_path)
    target = folder / ("model.zip" if named == "model.zip" else "config.yml")
    corrupt(target)
    with pytest.raises(ConfigError) as error:
        cropnav_gym.load(folder)
    assert str(folder / named) in str(error.value)


def test_the_zip_named_is_the_zip_loaded(tmp_path):
    folder = _copy_agent(tmp_path)
    with pytest.raises(FileNotFoundError, match=r"anything\.zip"):
        cropnav_gym.load(folder / "anything.zip")  # not folder/model.zip
    # another task's model under another name: refused for its spaces, so it was the one read
    shutil.copy(AGENTS / "ppo_assist" / "model.zip", folder / "other.zip")
    with pytest.raises(ConfigError, match=r"other\.zip: its policy is for observations"):
        cropnav_gym.load(folder / "other.zip")
    (folder / "model.zip").write_bytes(b"")  # the named zip is all that is read
    shutil.copy(SOURCE / "model.zip", folder / "best_model.zip")
    agent, env = cropnav_gym.load(folder / "best_model.zip")
    env.close()
    assert agent.observation_space == env.observation_space


def test_an_unknown_env_kwarg_is_a_config_error_naming_it():
    with pytest.raises(ConfigError, match="takes no keyword argument 'bogus'"):
        cropnav_gym.load(SOURCE, bogus=1)


@settings(max_examples=12)
@given(
    cut=st.integers(0, len(MODEL) - 1),
    flips=st.lists(st.tuples(st.integers(0, len(MODEL) - 1), st.integers(0, 7)), max_size=8),
)
def test_any_cut_or_flipped_model_zip_loads_sound_or_is_refused(tmp_path_factory, cut, flips):
    """Truncated or bit-flipped zips: either a model that acts in its env's action space, or a
    ConfigError naming the zip; never another exception."""
    folder = _copy_agent(tmp_path_factory.mktemp("agent"))
    data = bytearray(MODEL if flips else MODEL[:cut])
    for index, bit in flips:
        data[index] ^= 1 << bit
    (folder / "model.zip").write_bytes(bytes(data))
    try:
        agent, env = cropnav_gym.load(folder)
    except ConfigError as error:
        assert str(folder / "model.zip") in str(error)
        return
    try:
        observation, _ = env.reset(seed=1_000_000)
        action, _ = agent.predict(observation, deterministic=True)
        assert env.action_space.contains(np.asarray(action, dtype=env.action_space.dtype))
    finally:
        env.close()


def test_the_ppo_driver_checks_the_agent_as_load_does(tmp_path):
    from cropnav_gym.experiments.drivers import make_driver

    folder = _copy_agent(tmp_path)
    shutil.copy(AGENTS / "ppo_assist" / "config.yml", folder / "config.yml")
    (folder / "state.json").unlink()
    with pytest.raises(ConfigError, match="its policy is for observations"):
        make_driver(f"ppo:{folder}")


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("{not json", "not valid JSON"),
        ("[]", "not a JSON object"),
        ('{"env_id": "CropNav-v0"}', "missing: env_kwargs, env_steps"),
        (
            '{"env_steps": 1, "iterations": 1, "recipe_hash": "x", "env_id": "Nope-v0", '
            '"env_kwargs": {}}',
            "not a registered env id",
        ),
        (
            '{"env_steps": 1, "iterations": 1, "recipe_hash": "x", "env_id": "CropNav-v0", '
            '"env_kwargs": {}}',
            "no policy checkpoint",
        ),
    ],
)
def test_an_rllib_run_folder_is_checked_before_ray_reads_it(tmp_path, content, message):
    from cropnav_gym.experiments.drivers import RLLIB_RUN_FILE, check_rllib_run

    (tmp_path / RLLIB_RUN_FILE).write_text(content)
    with pytest.raises(ConfigError, match=message) as error:
        check_rllib_run(tmp_path)
    assert str(tmp_path) in str(error.value)


@pytest.mark.parametrize(
    ("damaged", "content"), [("model.zip", MODEL[:30_000]), ("state.json", b"{cut")]
)
def test_the_learned_suite_checks_its_agents_before_the_first_run(
    tmp_path, monkeypatch, capsys, damaged, content
):
    agents = tmp_path / "agents"
    shutil.copytree(AGENTS, agents, symlinks=True)
    (agents / "ppo_supervisor" / damaged).write_bytes(content)
    _refuse_work(monkeypatch, "cropnav_gym.experiments.experiment", "run_tasks")
    args = ["experiment", "learned", "--quick", "--agents", str(agents)]
    assert main([*args, "--out", str(tmp_path / "out")]) == 2
    (error,) = capsys.readouterr().err.strip().splitlines()
    assert str(agents / "ppo_supervisor" / damaged) in error


def test_the_cli_refuses_a_cut_model_zip_in_one_line_and_publishes_nothing(tmp_path):
    folder = _copy_agent(tmp_path)
    (folder / "model.zip").write_bytes(MODEL[:20_000])
    out = tmp_path / "zoo"
    result = _cli("zoo", "export", str(folder), "--out", str(out))
    _one_line_error(result, str(folder / "model.zip"), "damaged or cut short")
    assert not out.exists()


# ---- 3. datasets ------------------------------------------------------------------------------

COLLECT = ("dataset", "collect", "--driver", "oracle", "--env-id", "CropNav-v0")
COLLECT += ("--episodes", "3", "--max-steps", "3", "--dataset-id", "cropnav/default/kill-v0")


def _leftovers(root: Path) -> list[str]:
    return sorted(p.name for p in root.iterdir() if p.name.startswith((".cropnav", "tmp")))


def test_a_killed_collection_leaves_the_dataset_whole_or_not_at_all(tmp_path, monkeypatch, capsys):
    """``kill -9`` while driving and while the dataset is moved into place leaves no dataset
    (not even an empty one), only the collection's own hidden folder, which the next run
    removes; after the move the dataset is there whole."""
    root = tmp_path / "datasets"
    for point in ("after-episode", "before-move"):
        env = {"MINARI_DATASETS_PATH": str(root), "CROPNAV_DATASET_TEST_STOP": point}
        assert _cli(*COLLECT, env=env).returncode == -signal.SIGKILL
        assert _leftovers(root), f"a kill {point} should leave the collection's own folder"
        assert not (root / "cropnav/default/kill-v0").exists()
    env = {"MINARI_DATASETS_PATH": str(root), "CROPNAV_DATASET_TEST_STOP": "after-move"}
    assert _cli(*COLLECT, env=env).returncode == -signal.SIGKILL

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    assert main(["dataset", "list"]) == 0  # and the dead collections' folders are removed
    (line,) = capsys.readouterr().out.splitlines()
    assert line.startswith("cropnav/default/kill-v0") and line.endswith("ok")
    assert "3 episodes" in line and "9 steps" in line
    assert _leftovers(root) == []
    assert len(list(minari.load_dataset("cropnav/default/kill-v0").iterate_episodes())) == 3


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: (d / "data").mkdir(parents=True), "metadata.json is missing"),
        (lambda d: d.mkdir(parents=True), "metadata.json is missing"),
        (
            lambda d: (
                (d / "data").mkdir(parents=True) or (d / "data/metadata.json").write_text("{")
            ),
            "metadata.json is damaged",
        ),
    ],
    ids=["empty data", "empty folder", "damaged metadata"],
)
def test_an_incomplete_dataset_is_listed_as_bad_and_its_id_refused(
    tmp_path, monkeypatch, capsys, make, message
):
    root = tmp_path / "datasets"
    make(root / "cropnav/default/kill-v0")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    assert main(["dataset", "list"]) == 1
    (line,) = capsys.readouterr().out.splitlines()
    assert line.startswith("cropnav/default/kill-v0") and "BAD" in line and message in line
    assert main(list(COLLECT)) == 2
    (error,) = capsys.readouterr().err.strip().splitlines()
    assert "damaged or incomplete" in error and "cropnav/default/kill-v0" in error


def test_minaris_own_temporary_folder_is_reported(tmp_path, monkeypatch, capsys):
    root = tmp_path / "datasets"
    (root / "tmpab12cd34" / "data").mkdir(parents=True)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    assert main(["dataset", "list"]) == 1
    (line,) = capsys.readouterr().out.splitlines()
    assert "tmpab12cd34" in line and "interrupted Minari collection" in line


@pytest.mark.parametrize(
    ("dataset_id", "message"),
    [
        ("cropnav/default/noversion", "with a namespace and a version"),
        ("noversion", "with a namespace and a version"),
        ("nonamespace-v0", "with a namespace and a version"),
        ("cropnav/default/bad name-v0", "not a Minari id"),
        ("../../escape-v0", "not a Minari id"),
    ],
)
def test_a_bad_dataset_id_is_one_line(tmp_path, monkeypatch, capsys, dataset_id, message):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    args = [*COLLECT[:-1], dataset_id]
    assert main(args) == 2
    (error,) = capsys.readouterr().err.strip().splitlines()
    assert message in error and repr(dataset_id) in error


def _read_only(monkeypatch, folder: Path) -> None:
    """``folder`` as a read-only folder: root ignores chmod, so ``os.access`` says so."""
    real = os.access

    def access(path, mode, *args, **kwargs):
        if Path(path) == folder and mode & os.W_OK:
            return False
        return real(path, mode, *args, **kwargs)

    monkeypatch.setattr(fileio.os, "access", access)


@pytest.mark.parametrize("root_kind", ["a file", "under a file", "read-only"])
@pytest.mark.parametrize("command", ["collect", "list"])
def test_a_bad_minari_root_is_one_line(tmp_path, monkeypatch, capsys, root_kind, command):
    (tmp_path / "file").write_text("")
    root = {
        "a file": tmp_path / "file",
        "under a file": tmp_path / "file" / "datasets",
        "read-only": tmp_path / "datasets",
    }[root_kind]
    if root_kind == "read-only":
        root.mkdir()
        _read_only(monkeypatch, root)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    code = main(list(COLLECT) if command == "collect" else ["dataset", "list"])
    if command == "list" and root_kind == "read-only":  # listing needs no writing
        assert code == 0
        return
    assert code == 2
    (error,) = capsys.readouterr().err.strip().splitlines()
    assert "MINARI_DATASETS_PATH" in error and str(root) in error


def test_a_bad_minari_root_in_a_subprocess_is_one_line_without_a_traceback(tmp_path):
    (tmp_path / "file").write_text("")
    result = _cli(*COLLECT, env={"MINARI_DATASETS_PATH": str(tmp_path / "file")})
    _one_line_error(result, "MINARI_DATASETS_PATH", str(tmp_path / "file"))


# ---- 4. where we write ------------------------------------------------------------------------


def _quick_experiment(out: Path) -> list[str]:
    return ["experiment", "paper", "--quick", "--only", "cropnav", "--out", str(out)]


@pytest.mark.parametrize(
    ("taken", "named"),
    [
        ("figures", "figures"),
        ("video.mp4/", "video.mp4"),
        ("paired.md/", "paired.md"),
        ("table.md/", "table.md"),
        ("figures/comparison.png/", "comparison.png"),
    ],
)
def test_experiment_checks_every_output_before_the_first_run(
    tmp_path, monkeypatch, capsys, taken, named
):
    out = tmp_path / "results"
    path = out / taken.rstrip("/")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.mkdir() if taken.endswith("/") else path.write_text("")  # a folder where a file goes
    _refuse_work(monkeypatch, "cropnav_gym.experiments.experiment", "run_experiment")
    assert main(_quick_experiment(out)) == 2
    (error,) = capsys.readouterr().err.strip().splitlines()
    assert named in error and "cannot write" in error


def test_tune_checks_its_outputs_before_the_search(tmp_path, monkeypatch, capsys):
    _refuse_work(monkeypatch, "cropnav_gym.experiments.tuning", "tune")
    (tmp_path / "file").write_text("")
    (tmp_path / "tuned.json").mkdir()  # where the search's record goes
    read_only = tmp_path / "read-only"
    read_only.mkdir()
    _read_only(monkeypatch, read_only)
    for out, named in [
        (tmp_path / "file" / "tuned.yaml", "not a folder"),
        (read_only / "tuned.yaml", "read-only"),
        (tmp_path / "tuned.yaml", "tuned.json"),
        (tmp_path / "tuned.json", "search's record"),
    ]:
        assert main(["tune", "--out", str(out)]) == 2
        (error,) = capsys.readouterr().err.strip().splitlines()
        assert named in error
    assert sorted(p.name for p in read_only.iterdir()) == []


def test_train_checks_its_run_folder_before_training(tmp_path, monkeypatch, capsys):
    _refuse_work(monkeypatch, "cropnav_gym.rl.train", "train")
    (tmp_path / "file").write_text("")
    taken = tmp_path / "runs" / "ppo" / "CropNav-Supervisor-v0_seed0" / "model.zip"
    taken.mkdir(parents=True)
    for out, named in [(tmp_path / "file", "not a folder"), (tmp_path / "runs", "model.zip")]:
        args = ["train", "ppo", "--env-id", "CropNav-Supervisor-v0", "--out", str(out)]
        assert main(args) == 2
        (error,) = capsys.readouterr().err.strip().splitlines()
        assert named in error


@pytest.mark.parametrize("where", ["under a file", "read-only", "ppo a file"])
def test_zoo_export_checks_its_folder_before_writing(tmp_path, monkeypatch, capsys, where):
    (tmp_path / "file").write_text("")
    out = {"under a file": tmp_path / "file" / "zoo", "read-only": tmp_path / "zoo"}.get(
        where, tmp_path / "zoo"
    )
    if where == "read-only":
        out.mkdir()
        _read_only(monkeypatch, out)
    if where == "ppo a file":
        out.mkdir()
        (out / "ppo").write_text("")
    assert main(["zoo", "export", str(SOURCE), "--out", str(out)]) == 2
    (error,) = capsys.readouterr().err.strip().splitlines()
    assert "cannot write" in error and str(tmp_path) in error


def test_a_zoo_export_replaces_the_previous_one_whole(tmp_path):
    from cropnav_gym.zoo import export_agent

    out = tmp_path / "zoo"
    first = export_agent(SOURCE, out)
    (first / "stale.txt").write_text("from the previous export")
    assert export_agent(SOURCE, out) == first
    assert not (first / "stale.txt").exists()
    assert sorted(p.name for p in (out / "ppo").iterdir()) == [first.name]  # no staging left
    assert (first / "CropNav-Supervisor-v0.zip").read_bytes() == MODEL
    assert sorted(p.name for p in first.iterdir()) == [
        "CropNav-Supervisor-v0",
        "CropNav-Supervisor-v0.zip",
    ]

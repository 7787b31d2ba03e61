"""The paper's experiment protocols (§III, Table I) and the stress suite over envs/*.yaml."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from cropnav_gym.experiments.drivers import DRIVERS


@dataclass(frozen=True)
class PaperResult:
    """One block of the paper's Table I (totals over its runs)."""

    runs: int
    recoveries: int | None  # None: the protocol has no recovery
    interventions: int
    m_per_intervention: float


@dataclass(frozen=True)
class Protocol:
    """One row of the table: a driver on an env, run over seeds."""

    name: str  # key in tables and file names
    title: str  # what the table and the figure call it
    env_id: str
    driver: str  # key of DRIVERS
    scenario: str | None = None  # scenario override (preset name or YAML path) for the env
    paper: PaperResult | None = None  # the paper's figures, where it has them

    def __post_init__(self) -> None:
        if self.driver not in DRIVERS:
            raise ValueError(f"driver: unknown {self.driver!r}; known: {', '.join(DRIVERS)}")

    @property
    def env_kwargs(self) -> dict[str, str]:
        return {} if self.scenario is None else {"scenario": self.scenario}


SERPENTINE = "CropNav-Serpentine-v0"

#: Table I of the paper, in its order.
PAPER_PROTOCOLS: tuple[Protocol, ...] = (
    Protocol(
        "gnss_only",
        "GNSS-only navigation (w/ recovery)",
        SERPENTINE,
        "gnss-only",
        paper=PaperResult(runs=1, recoveries=17, interventions=2, m_per_intervention=120.0),
    ),
    Protocol(
        "no_recovery",
        "CropNav w/o recovery",
        SERPENTINE,
        "no-recovery",
        paper=PaperResult(runs=5, recoveries=None, interventions=10, m_per_intervention=290.0),
    ),
    Protocol(
        "cropnav",
        "CropNav w/ recovery",
        SERPENTINE,
        "cropnav",
        paper=PaperResult(runs=6, recoveries=17, interventions=4, m_per_intervention=885.0),
    ),
    Protocol(
        "long_path",
        "Long path, 1.2 km (CropNav w/ recovery)",
        "CropNav-LongPath-v0",
        "cropnav",
        paper=PaperResult(runs=2, recoveries=16, interventions=1, m_per_intervention=2400.0),
    ),
)


def stress_protocols(folder: str | Path = "envs") -> tuple[Protocol, ...]:
    """The three serpentine protocols on every scenario YAML in ``folder``, file by file."""
    folder = Path(folder)
    files = sorted(folder.glob("*.yaml")) if folder.is_dir() else []
    if not files:
        raise FileNotFoundError(
            f"no scenario files (*.yaml) in {str(folder)!r}: the stress suite runs the repo's "
            "envs/ folder (run from the repo root) or the folder given"
        )
    protocols = []
    for path in files:
        for base in PAPER_PROTOCOLS[:3]:
            protocols.append(
                Protocol(
                    f"{path.stem}/{base.name}",
                    f"{path.stem}: {base.title}",
                    base.env_id,
                    base.driver,
                    scenario=str(path),
                )
            )
    return tuple(protocols)


#: Suite names for ``cropnav experiment``.
SUITES = ("paper", "stress")


def suite_protocols(suite: str, scenarios: str | Path = "envs") -> tuple[Protocol, ...]:
    """The protocols of ``suite`` ("paper" or "stress")."""
    if suite == "paper":
        return PAPER_PROTOCOLS
    if suite == "stress":
        return stress_protocols(scenarios)
    raise ValueError(f"suite: unknown {suite!r}; known: {', '.join(SUITES)}")

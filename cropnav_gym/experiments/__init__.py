"""The paper's experiments (§III, Table I): protocols, the parallel runner, metrics, tables,
figures and videos. ``cropnav experiment paper`` runs them; see docs/experiments.md."""

from cropnav_gym.experiments.experiment import Results, Settings, run_experiment
from cropnav_gym.experiments.protocols import PAPER_PROTOCOLS, Protocol, suite_protocols

__all__ = [
    "PAPER_PROTOCOLS",
    "Protocol",
    "Results",
    "Settings",
    "run_experiment",
    "suite_protocols",
]

"""Expert datasets: episodes of a driver on an env id, written as Minari datasets.

:func:`~cropnav_gym.datasets.collection.collect` runs a driver of
:mod:`cropnav_gym.experiments.drivers` (the CropNav stack, its ablations, the oracle, or a trained
agent ``ppo:<folder>``) for some episodes and writes what a ``minari.DataCollector`` records:
observations, actions, rewards, terminations, truncations, the per-step ``info``
(``record_infos``), each episode's seed, and the env's spec with its kwargs, so that
``minari.load_dataset(id).recover_environment()`` makes the same env.

Dataset ids follow Minari's ``namespace/env_name/dataset_name-vN``: ``cropnav/<env>/<driver>-vN``,
where ``<env>`` is the env id's name (``CropNav-Serpentine-v0`` -> ``serpentine``,
``CropNav-v0`` -> ``default``) and ``<driver>`` the driver's name (``ppo:agents/ppo_row_follow``
-> ``ppo_row_follow``). Minari never overwrites a dataset: a new collection of the same env and
driver (another driver config, more episodes, a changed env) takes the next version.

Seeds come from the evaluation split (:mod:`cropnav_gym.seeds`) unless ``split="train"``:
demonstrations that a learner trains on must come from the train split, as the project's own
imitation's do; an evaluation-split dataset is for offline evaluation only.

A dataset is there whole or not at all: a collection writes it in a hidden folder of the Minari
root and renames it into place once complete; the folder of a collection that died (``kill -9``)
is removed by the next ``collect`` or ``list``
(:mod:`~cropnav_gym.datasets.staging`). :func:`~cropnav_gym.datasets.checks.local_datasets`
lists what Minari itself passes over (a dataset folder without its files or metadata, Minari's
own temporary folders) as damaged.

The modules: :mod:`~cropnav_gym.datasets.collection` (plan and collect),
:mod:`~cropnav_gym.datasets.ids`, :mod:`~cropnav_gym.datasets.staging`,
:mod:`~cropnav_gym.datasets.checks` (list and check), :mod:`~cropnav_gym.datasets.root` (Minari
and its folder) and :mod:`~cropnav_gym.datasets.command` (``cropnav dataset``).

Minari is an optional dependency (the ``datasets`` extra, also in ``dev``); Minari keeps its
datasets under ``~/.minari/datasets`` or ``$MINARI_DATASETS_PATH``.
"""

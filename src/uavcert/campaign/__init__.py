"""Many independent jobs: worker pools, and campaigns of (environment, controller) verifications.

Modules: ``_engine`` (local process pools, Dask), ``_config`` (the campaign file),
``_tasks`` (tasks, ``results.csv``, :func:`run_campaign`), ``_stats`` (statistics and the
HTML summary), ``_tune`` (gain search).

The rest of the package never starts processes itself; it takes a ``mapper`` (a function
like ``map``) and this module supplies real ones (:func:`process_map`, and
:func:`process_imap`, which yields each result as it is done).

A **campaign** (``uavcert campaign CONFIG.toml --out DIR``) draws random forests from a
distribution, pairs each with every controller (and sensor) of the config, and runs one
task per pair: :func:`uavcert.pipeline.verify` with reduced-cost options plus the
empirical safe set of the true loop (with a ``[cells]`` table,
:func:`uavcert.region.verify_region` instead: region certificates made of slab chains,
compared on the coverage of X0). Tasks are independent and small (a scenario
dictionary and an options dictionary), so they run on a local process pool (default,
every core) or on a Dask distributed cluster (``scheduler=ADDRESS``). Each finished task
is appended at once as one row of ``DIR/results.csv``; a task whose row is already there
(same inputs: the ``key`` column hashes them) is not run again, and a task that raises is
recorded with its error. :func:`campaign_statistics` compares the controllers (verified
rate, mean certified fraction and empirical crash rate with 95 % intervals, paired
differences on the same environments with a Wilcoxon signed-rank test), and
:func:`write_summary` writes ``summary.json``, box/violin plots and ``summary.html``.

:func:`tune` searches one controller's gains with scipy's differential evolution to
maximise the mean certified fraction over training environments and reports the result
on held-out ones.
"""

from __future__ import annotations

from uavcert.campaign._config import CAMPAIGN_CELLS_DEFAULTS as CAMPAIGN_CELLS_DEFAULTS
from uavcert.campaign._config import CAMPAIGN_FORMAT as CAMPAIGN_FORMAT
from uavcert.campaign._config import CAMPAIGN_VERIFY_DEFAULTS as CAMPAIGN_VERIFY_DEFAULTS
from uavcert.campaign._config import CampaignConfig as CampaignConfig
from uavcert.campaign._config import ControllerSpec as ControllerSpec
from uavcert.campaign._config import EnvironmentSpec as EnvironmentSpec
from uavcert.campaign._config import SensorSpec as SensorSpec
from uavcert.campaign._config import TuneSpec as TuneSpec
from uavcert.campaign._config import campaign_from_dict as campaign_from_dict
from uavcert.campaign._config import cell_options as cell_options
from uavcert.campaign._config import load_campaign as load_campaign
from uavcert.campaign._engine import default_workers as default_workers
from uavcert.campaign._engine import execute as execute
from uavcert.campaign._engine import process_imap as process_imap
from uavcert.campaign._engine import process_map as process_map
from uavcert.campaign._stats import campaign_statistics as campaign_statistics
from uavcert.campaign._stats import format_statistics as format_statistics
from uavcert.campaign._stats import mean_interval as mean_interval
from uavcert.campaign._stats import paired_comparison as paired_comparison
from uavcert.campaign._stats import write_summary as write_summary
from uavcert.campaign._tasks import COLUMNS as COLUMNS
from uavcert.campaign._tasks import DAMAGED_NAME as DAMAGED_NAME
from uavcert.campaign._tasks import CampaignRun as CampaignRun
from uavcert.campaign._tasks import DamagedLine as DamagedLine
from uavcert.campaign._tasks import Task as Task
from uavcert.campaign._tasks import environment as environment
from uavcert.campaign._tasks import make_tasks as make_tasks
from uavcert.campaign._tasks import read_results as read_results
from uavcert.campaign._tasks import run_campaign as run_campaign
from uavcert.campaign._tasks import run_task as run_task
from uavcert.campaign._tune import TuneResult as TuneResult
from uavcert.campaign._tune import tune as tune
from uavcert.campaign._tune import write_tuned as write_tuned

__all__ = [
    "process_imap",
    "process_map",
    "default_workers",
    "execute",
    "CAMPAIGN_FORMAT",
    "CAMPAIGN_VERIFY_DEFAULTS",
    "CAMPAIGN_CELLS_DEFAULTS",
    "cell_options",
    "COLUMNS",
    "EnvironmentSpec",
    "ControllerSpec",
    "SensorSpec",
    "TuneSpec",
    "CampaignConfig",
    "Task",
    "environment",
    "load_campaign",
    "campaign_from_dict",
    "make_tasks",
    "run_task",
    "read_results",
    "DamagedLine",
    "DAMAGED_NAME",
    "CampaignRun",
    "run_campaign",
    "campaign_statistics",
    "format_statistics",
    "mean_interval",
    "paired_comparison",
    "write_summary",
    "TuneResult",
    "tune",
    "write_tuned",
]

"""Monte Carlo landing campaigns: many seeded landings, in-process, vectorised over a batch.

Each batch of B landings is one :class:`sitl_bridge.world.World` (``batch=B``, 1 kHz physics: the
same numeric core the ``sitl-bridge`` process steps for one vehicle) flown by one
:class:`companion.control.law.LandingController` (``batch_shape=(B,)``: the same law the
``companion`` daemon runs with batch shape ``()``), or by the PID baseline
(:mod:`companion.control.baseline`), through the daemon's own landing procedure, with no sockets
in between. The modules, in the order a batch needs them:

* :mod:`~tools.campaign.spec`: the options' ranges, :class:`BatchTask` (one batch and its seed),
  :class:`CampaignSpec` (validation, the cells split into batches);
* :mod:`~tools.campaign.thrust`: :class:`PersonaThrust`, the persona's own thrust mapping applied
  to the batch;
* :mod:`~tools.campaign.sequencer`: :class:`BatchLanding`, :class:`companion.procedure.LandingProcedure`
  and the state machine driven without a link (a batch starts in CLIMB);
* :mod:`~tools.campaign.history`: :class:`TickHistory`, the tick-rate truth the metrics need;
* :mod:`~tools.campaign.batch`: :func:`run_batch`, one batch in this process (the lockstep loop,
  then :func:`tools.landing_metrics.compute_metrics`);
* :mod:`~tools.campaign.runner`: :func:`run_tasks`, many batches in this process, over at most 2
  worker processes or on a Dask cluster, with a progress bar on stderr;
* :mod:`~tools.campaign.summary`, :mod:`~tools.campaign.results`, :mod:`~tools.campaign.plots`: the
  statistics per cell, ``landings.csv`` / ``summary.csv`` / ``summary.json``, the figures;
* :mod:`~tools.campaign.cli`: ``python -m tools.campaign``;
* :mod:`~tools.campaign.ship`: the ship underway (``--ships``, ``--ship-speeds-kn``,
  ``--wave-headings``): the deck's attitude and the pad's acceleration fed to the controller, the
  deck limits per member, the figures against the moving pad and the wave-offs by cause
  (``ship_summary.csv``: per preset, speed and wave heading over the sea states).

Seeds: batch ``j`` of a campaign with seed ``s`` on sea ``n`` flies the world seeded with
``SeedSequence([s, n, j])``; the persona and the controller are not part of the seed, so PX4 and
ArduPilot, the invariant-ellipsoid law and the PID baseline meet the same seas, winds and noise.
A landing is identified by (seed, sea, batch, member) and depends on the batch size.

    python -m tools.campaign --n 200 --sea-states 3,4,5,6,7 --personas px4,ardupilot --controllers ie,pid
    python -m tools.campaign --n 50 --sea-states 3,4,5,6 --gains matched --profile tools/campaign/ship_profile.yaml \
        --ships frigate,patrol,workboat --ship-speeds-kn 0,5,10,15 --wave-headings head,bow-quartering,beam,following
"""

from __future__ import annotations

from companion.control.baseline import CONTROLLERS
from tools.campaign.batch import run_batch
from tools.campaign.cli import build_parser, main
from tools.campaign.history import TickHistory
from tools.campaign.plots import plot_campaign
from tools.campaign.results import CSV_COLUMNS, read_csv, write_csv, write_outputs
from tools.campaign.runner import Progress, run_tasks
from tools.campaign.sequencer import BatchLanding
from tools.campaign.ship import SHIP_KEYS, WAVE_HEADINGS
from tools.campaign.spec import (
    ESTIMATOR_ERROR_CHOICES,
    MAX_WORKERS,
    PERSONAS,
    PROG,
    SEA_CHOICES,
    BatchTask,
    CampaignError,
    CampaignSpec,
    resolve_gain_file,
)
from tools.campaign.summary import ship_table, summarize
from tools.campaign.thrust import PersonaThrust

__all__ = [
    "CONTROLLERS",
    "CSV_COLUMNS",
    "ESTIMATOR_ERROR_CHOICES",
    "MAX_WORKERS",
    "PERSONAS",
    "PROG",
    "SEA_CHOICES",
    "SHIP_KEYS",
    "WAVE_HEADINGS",
    "BatchLanding",
    "BatchTask",
    "CampaignError",
    "CampaignSpec",
    "PersonaThrust",
    "Progress",
    "TickHistory",
    "build_parser",
    "main",
    "plot_campaign",
    "read_csv",
    "resolve_gain_file",
    "run_batch",
    "run_tasks",
    "ship_table",
    "summarize",
    "write_csv",
    "write_outputs",
]

"""The synthetic safety-critical driving benchmark, simulated with Eclipse SUMO.

* :mod:`~cftraj.sim.scenarios`: the four scenarios (network, demand, drivers of a run);
* :mod:`~cftraj.sim.drivers`: per-vehicle driver parameter ranges;
* :mod:`~cftraj.sim.network`: plain-XML road networks compiled by ``netconvert``;
* :mod:`~cftraj.sim.runner`: one run in-process through ``libsumo``, recorded at 10 Hz;
* :mod:`~cftraj.sim.clips` and :mod:`~cftraj.sim.events`: 8 s clips and their labels;
* :mod:`~cftraj.sim.generate`: the run plan, parallel generation, shards and manifest.

Loading the result for models is :mod:`cftraj.data.synthetic`.
"""

from cftraj.sim.drivers import PROFILES, Range, sample_vtype
from cftraj.sim.generate import (
    DEFAULT_CLIPS,
    RunPlan,
    dataset_stats,
    generate_dataset,
    generate_run,
    make_plan,
    read_manifest,
)
from cftraj.sim.runner import Recording, simulate
from cftraj.sim.scenarios import SCENARIOS, RunSetup, make_setup
from cftraj.sim.sumo import SimulationError

__all__ = [
    "DEFAULT_CLIPS",
    "PROFILES",
    "SCENARIOS",
    "Range",
    "Recording",
    "RunPlan",
    "RunSetup",
    "SimulationError",
    "dataset_stats",
    "generate_dataset",
    "generate_run",
    "make_plan",
    "make_setup",
    "read_manifest",
    "sample_vtype",
    "simulate",
]

"""The paper's experiments (Sec. V): comparison, ablations, sweeps, training, complexity and
CSI-overhead tables, each a list of runs mapped over a backend and then aggregated.

=================  ==========================================================================
``registry``       the experiments as arms x seeds -> :class:`RunSpec` (one run folder each);
                   their measured relative costs in ``costs.yaml``
``methods``        one :class:`~sagin.experiments.methods.Method` per run kind (learned, AO,
                   greedy, bound, probe; a plugin registers its own)
``runner``         :func:`execute_run`: one run into its folder; ``done.json`` marks it done
``runfiles``       the files of a run the experiments read back (evaluations, training.csv)
``measure``        multiplications, inference time and CSI counters of a run
``backends``       :class:`LocalBackend` (processes) and :class:`RayBackend` (``sagin[ray]``)
``driver``         :func:`run_experiment`: skip finished runs, prepare maps, run, aggregate
``aggregate``      run folders -> CSV, markdown, mean and 95 % CI over seeds; ``plots``: PNGs
``tables``         Tables online_complexity and csi_overhead2
``estimate``       an experiment's cost at a profile from a measured fraction
``records``        finished run folders read back; results as data (``--export``)
``rebuild``        every committed folder's tables again from its runs (``rebuild``)
=================  ==========================================================================

Command line: ``python -m sagin.experiments NAME --profile quick --seeds 3`` (see
``__main__``).
"""

from sagin.experiments.backends import LocalBackend, RayBackend, make_backend
from sagin.experiments.driver import ExperimentReport, default_root, run_experiment
from sagin.experiments.registry import EXPERIMENTS, Experiment, RunSpec, get_experiment
from sagin.experiments.runner import RunResult, execute_run, is_finished

__all__ = [
    "EXPERIMENTS",
    "Experiment",
    "ExperimentReport",
    "LocalBackend",
    "RayBackend",
    "RunResult",
    "RunSpec",
    "default_root",
    "execute_run",
    "get_experiment",
    "is_finished",
    "make_backend",
    "run_experiment",
]

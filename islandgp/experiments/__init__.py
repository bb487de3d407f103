"""`islandgp experiment`: the source study's four experiments, and the noise study its
further work names (docs/results/noise.md), with reports and figures.

    islandgp experiment depth|memory|islands|generalisation|noise \\
        --scale smoke|small|standard|paper \\
        [--repetitions N] [--coordinator URL --token T] --out DIR

Each run is a JobSpec (the same JSON as `POST /api/v1/jobs`). Without `--coordinator`
runs go to local processes using every core (one single-threaded population each; an
island run is a local archipelago over Zenoh); with it every run is a job submitted
over REST, and the runs spread over all of the coordinator's workers. Finished runs are
kept as `runs/<config>-r<k>.json` and never redone, so an interrupted experiment resumes.
"""

from islandgp.experiments.plan import REFERENCE, REFERENCE_OF, SCALES, STUDIES, Run, plan
from islandgp.experiments.study_report import write_report
from islandgp.experiments.study_runner import run_study

__all__ = [
    "REFERENCE",
    "REFERENCE_OF",
    "SCALES",
    "STUDIES",
    "Run",
    "plan",
    "run_study",
    "write_report",
]

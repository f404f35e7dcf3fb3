"""What the prediction of the truck ahead costs beside ``vahead analyze``, on 1 h and 10 h drives.

    python benchmarks/bench_prediction.py [--hours 1 10] [--repeat 3]

The drives are those of benchmarks/bench_pipeline.py (scenario ``thesis``, cached in
``benchmarks/_work/``; the 10 h drive joins two 5 h pieces). Per drive it prints, in seconds
(best of ``--repeat``): the whole ``analyze_log`` job on the MCAP file with the report and
without it, the estimation alone (``analyze_frame``, robust method), and ``predict_drive``
plus ``write_predictions`` on that result, and the prediction's share of the job; then the
hindsight scores analyze adds (``AnalyzeJob.score``: the thesis method's pass on the same frame,
its prediction and the scoring), which the job figures include.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _common import best_of  # noqa: E402
from bench_pipeline import make_inputs  # noqa: E402
from vahead_cli.apps.jobs import AnalyzeJob, analyze_log  # noqa: E402
from vahead_cli.apps.options import DEFAULT_OPTIONS  # noqa: E402
from vahead_cli.estimation.methods import get_estimator  # noqa: E402
from vahead_cli.estimation.pipeline import analyze_frame  # noqa: E402
from vahead_cli.prediction import predict_drive  # noqa: E402
from vahead_cli.readers import read_drive  # noqa: E402
from vahead_cli.runfolder.predictions import write_predictions  # noqa: E402


def bench(hours: int, repeat: int) -> None:
    """Print the figures of one drive."""
    log = make_inputs(hours)["mcap"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        counter = iter(range(10_000))

        def job(report: bool) -> None:
            options = replace(DEFAULT_OPTIONS, report=report, progress=False)
            analyze_log([log], out / f"run{next(counter)}", options)

        t_job = best_of(repeat, lambda: job(True))
        t_noreport = best_of(repeat, lambda: job(False))
        frame = read_drive([log])
        estimator = get_estimator("vahead")
        t_est = best_of(repeat, lambda: analyze_frame(frame, estimator=estimator))
        result = analyze_frame(frame, estimator=estimator)
        t_pred = best_of(repeat, lambda: predict_drive(result))
        prediction = predict_drive(result)
        t_write = best_of(repeat, lambda: write_predictions(out / "pred", prediction))
        job_of = AnalyzeJob()
        t_score = best_of(repeat, lambda: job_of.score(frame, result.settings, result, prediction))
    rows = len(prediction.predictions)
    print(
        f"{hours:>3} h  analyze {t_job:7.2f} s  (no report {t_noreport:6.2f} s, estimation "
        f"{t_est:6.2f} s)  predict {t_pred:6.2f} s + write {t_write:5.2f} s  "
        f"({rows} rows, {len(prediction.climbs)} climbs)  share of analyze "
        f"{100 * (t_pred + t_write) / t_job:4.1f} %  of analyze without report "
        f"{100 * (t_pred + t_write) / t_noreport:4.1f} %;  scores (thesis pass + scoring) "
        f"{t_score:6.2f} s = {100 * t_score / t_job:4.1f} % of analyze"
    )


def main() -> None:
    """Command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=int, nargs="+", default=[1, 10])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    for hours in args.hours:
        bench(hours, args.repeat)


if __name__ == "__main__":
    main()

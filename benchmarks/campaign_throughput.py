"""Campaign throughput: runs per second with 1 and 2 Dask workers, measured in the same run.

Both clusters are started first; then the same campaign (same settings, a new folder each
time) runs on them in turn, 1 worker, 2 workers, 1, 2, ... so that the load of a shared
machine affects both. The time is that of the closed loops (tasks, scheduling, Parquet
parts), without the designs and the report. Prints the median and p90 of the runs per
second for each, and the scaling ratio (2 workers / 1 worker; ideal 2).

    python benchmarks/campaign_throughput.py [--runs 40] [--repeats 3] [--t-final 1.0]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import tempfile
from pathlib import Path

import numpy as np

import lurempc as lm
from lurempc.campaign._dask import QUIET_SCHEDULER
from lurempc.campaign._plant import load_campaign_plant
from lurempc.campaign._runner import RUNNERS

WORKERS = (1, 2)

# -- The simulator speed-up: engines compared on the same campaign --------------------------------
# The faster engine for gain-scheduled laws (lurempc._fastsim) registers itself in
# lurempc.campaign._runner.RUNNERS when it lands; every engine found there is then timed
# below on the same campaign, interleaved with "simulate", and its speed-up reported.
# TODO(fast engine): give its name here if it should not be picked up automatically.
ENGINES = tuple(RUNNERS)


def campaign_rate(client, plant, out: Path, args, engine: str) -> float:
    res = lm.campaign(
        plant,
        out=out,
        controllers=args.controllers.split(","),
        runs=args.runs,
        t_final=args.t_final,
        seed=1,
        batch_size=args.batch_size,
        engine=engine,
        client=client,
        report=False,
    )
    return float(res.summary["timing"]["runs_per_second"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20, help="runs per controller (default 20)")
    parser.add_argument("--controllers", default="linear,offline", help="default linear,offline")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--t-final", type=float, default=1.0)
    parser.add_argument("--batch-size", type=int, default=5)
    args = parser.parse_args()
    logging.getLogger("distributed").setLevel(logging.ERROR)
    from distributed import Client, LocalCluster

    arm = load_campaign_plant("arm")
    plant = dataclasses.replace(arm, settings=dataclasses.replace(arm.settings, n_ellipsoids=5))
    clusters = {
        k: LocalCluster(
            n_workers=k,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            scheduler_kwargs=QUIET_SCHEDULER,
            silence_logs=logging.ERROR,
        )
        for k in WORKERS
    }
    clients = {k: Client(c) for k, c in clusters.items()}
    logging.getLogger("distributed").setLevel(logging.ERROR)
    rates: dict[tuple[int, str], list[float]] = {(k, e): [] for k in WORKERS for e in ENGINES}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for r in range(args.repeats):
                for e in ENGINES:
                    for k in WORKERS:
                        rate = campaign_rate(clients[k], plant, Path(tmp) / f"{e}-{k}-{r}", args, e)
                        rates[(k, e)].append(rate)
                        print(f"repeat {r}: engine {e}, {k} worker(s): {rate:.2f} runs/s", flush=True)
    finally:
        for c in clients.values():
            c.close()
        for c in clusters.values():
            c.close()
    total = args.runs * len(args.controllers.split(","))
    print(f"\n{total} runs of {args.t_final:g} s per campaign ({args.controllers}), {args.repeats} repeats")
    for e in ENGINES:
        for k in WORKERS:
            v = np.array(rates[(k, e)])
            print(f"engine {e:10s} {k} worker(s): median {np.median(v):.2f} runs/s, p90 {np.quantile(v, 0.9):.2f}")
        ratio = np.array(rates[(2, e)]) / np.array(rates[(1, e)])
        print(
            f"engine {e:10s} scaling 2/1 workers: median {np.median(ratio):.2f} (min {ratio.min():.2f}, "
            f"max {ratio.max():.2f}; ideal 2)"
        )
    for e in ENGINES[1:]:  # the simulator speed-up, once the fast engine is there
        for k in WORKERS:
            s = np.array(rates[(k, e)]) / np.array(rates[(k, "simulate")])
            print(f"speed-up {e} / simulate, {k} worker(s): median {np.median(s):.2f}, p90 {np.quantile(s, 0.9):.2f}")


if __name__ == "__main__":
    main()

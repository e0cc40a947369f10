"""A parameter sweep: two TBG protocols x two prescribed times x two disturbances, 10 seeds each.

    python examples/sweep.py                                  # serial, in this process
    python examples/sweep.py --executor process --workers 4   # a local process pool
    python examples/sweep.py --executor dask                  # a local Dask cluster (pip install 'ptc-env[dask]')
    python examples/sweep.py --executor dask --address tcp://scheduler:8786
    python examples/sweep.py --executor ray                   # a local Ray (pip install 'ptc-env[ray]')
    python examples/sweep.py --executor ray --address auto    # a running Ray cluster

The rows are the same whichever executor runs them; the script prints where it wrote its CSV.
"""

from __future__ import annotations

import argparse
import contextlib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from baselines.harness.sweep import RayExecutor, grid, sweep, write_rows

BASE = {
    "scenario": "paper_g2",
    "env": {"dt": 1e-3, "initial_state": "uniform"},
    "seeds": {"start": 0, "count": 10},
    "tol": 1e-2,
}


@contextlib.contextmanager
def executor(kind: str, address: str | None, workers: int):
    if kind == "serial":
        yield None
    elif kind == "process":
        with ProcessPoolExecutor(max_workers=workers) as pool:
            yield pool
    elif kind == "dask":
        from distributed import Client

        client = Client(address) if address else Client(processes=True, n_workers=workers, threads_per_worker=1)
        with client:
            yield client.get_executor()
    else:
        ray = RayExecutor(address, init_kwargs={} if address else {"num_cpus": workers})
        try:
            yield ray
        finally:
            ray.shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--executor", choices=("serial", "process", "dask", "ray"), default="serial")
    parser.add_argument("--address", help="a Dask scheduler or Ray cluster address (default: start a local one)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--out", type=Path, default=Path("results/sweep/rows.csv"), help="a .csv or .parquet file, or a folder"
    )
    args = parser.parse_args()
    if args.out.is_dir() or not args.out.suffix:  # a folder: the rows go into rows.csv there
        args.out = args.out / "rows.csv"
    configs = grid(
        BASE,
        {"policy": ["tbg_linear", "tbg_robust"], "env.t_f": [3.0, 5.0], "env.disturbance": ["none", "paper"]},
    )
    with executor(args.executor, args.address, args.workers) as ex:
        rows = sweep(configs, ex)
    path = write_rows(rows, args.out)
    for r in rows:
        if r["episode"] == "all":
            print(
                f"{r['policy']:<11} t_f={r['env.t_f']:<4} {r['env.disturbance']:<5} "
                f"||e(t_f)|| median {r['e_tf.median']:.3g}  success {r['success_rate']:.0%}"
            )
    print(f"wrote {len(rows)} rows ({len(configs)} configurations) to {path}")


if __name__ == "__main__":
    main()

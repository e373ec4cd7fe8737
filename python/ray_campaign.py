#!/usr/bin/env python3
"""A parcel-lift Monte-Carlo campaign on a Ray cluster.

The index range 0..N is cut into chunks of K episodes; each chunk is one Ray task that runs
`parcel-lift campaign --range A..B --jobs 1` on whichever node Ray picks, and returns the
chunk's rows (Parquet and CSV) and summary. The driver merges them into one
`episodes.parquet` (pyarrow), one `episodes.csv` and the same `summary.json` as a local
`parcel-lift campaign` of the same envelope, seed and count; only `episodes_per_second`,
`wall_time_s`, `jobs` and the `ray` entry describe the cluster run instead.

    python python/ray_campaign.py --envelope thesis --count 2000 --seed 1 --chunk 50 \
        --address local --out out/ray-campaign

`--address auto` joins a running cluster (`ray start --head` on one machine, `ray start
--address HEAD:6379` on the others); `--address local` starts a private Ray on this machine
with `--cpus` CPUs. The binary (and the FMU, with `--controller fmu`) must be at the same path
on every node; an envelope file is sent with the tasks.
"""

import argparse
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import ray

ROOT = Path(__file__).resolve().parent.parent
BUILT_IN = ("thesis", "warehouse")


def find_binary(given):
    """The parcel-lift binary: --bin, $PARCEL_LIFT_BIN, PATH, or this checkout's release build."""
    for candidate in (given, os.environ.get("PARCEL_LIFT_BIN"), shutil.which("parcel-lift"), ROOT / "target/release/parcel-lift"):
        if candidate and Path(candidate).is_file():
            return str(Path(candidate).resolve())
    sys.exit("ray_campaign.py: no parcel-lift binary (pass --bin, set PARCEL_LIFT_BIN, or `cargo build --release`)")


@ray.remote(num_cpus=1)
def run_chunk(binary, envelope, envelope_text, count, seed, start, end, controller, fmu, plant, physics=None):
    """Episodes start..end of the campaign, on this node, one job."""
    with tempfile.TemporaryDirectory(prefix="parcel-lift-ray-") as tmp:
        if envelope_text is not None:
            # The same file name, so that the envelope's default name (its stem) is the same.
            path = Path(tmp) / Path(envelope).name
            path.write_text(envelope_text)
            envelope = str(path)
        out = Path(tmp) / "out"
        cmd = [binary, "campaign", "--envelope", envelope, "--count", str(count), "--seed", str(seed),
               "--range", f"{start}..{end}", "--jobs", "1", "--controller", controller, "--plant", plant,
               "--out", str(out)]
        if fmu:
            cmd += ["--fmu", fmu]
        if physics:
            cmd += ["--physics", physics]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}: {proc.stderr.strip()}")
        return {
            "start": start,
            "end": end,
            "host": socket.gethostname(),
            "parquet": (out / "episodes.parquet").read_bytes(),
            "csv": (out / "episodes.csv").read_text(),
            "summary": json.loads((out / "summary.json").read_text()),
        }


def wilson95(k, n):
    """Wilson score interval at 95 %, computed as src/campaign.rs computes it."""
    if n == 0:
        return [0.0, 1.0]
    z = 1.959963984540054
    k, n = float(k), float(n)
    p = k / n
    d = 1.0 + z * z / n
    centre = (p + z * z / (2.0 * n)) / d
    half = z / d * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n))
    return [max(centre - half, 0.0), min(centre + half, 1.0)]


def summarize(table, first, envelope_arg, wall, cpus, ray_info):
    """summary.json of the merged table, with the keys and values of a local campaign's."""
    n = table.num_rows
    success = table.column("success").to_pylist()
    failure = table.column("failure").to_pylist()
    breach = table.column("velocity_limit_exceeded").to_pylist()
    failures = sum(1 for s in success if not s)
    by_failure = {}
    for s, f in zip(success, failure):
        if not s:
            key = f if f is not None else "unknown"
            by_failure[key] = by_failure.get(key, 0) + 1
    cell = sum(1 for s in table.column("cell_success").to_pylist() if not s)
    thesis = sum(1 for s in table.column("thesis_success").to_pylist() if not s)
    envelope = dict(first["envelope"])
    envelope["source"] = envelope_arg
    rate = (lambda k: k / n) if n else (lambda k: float("nan"))
    return {
        "count": n,
        "indices": [0, n],
        "failures": failures,
        "failure_rate": rate(failures),
        "failure_rate_ci95": wilson95(failures, n),
        "by_failure": dict(sorted(by_failure.items())),
        "velocity_limit_exceeded": sum(1 for b in breach if b),
        "cell_failures": cell,
        "cell_failure_rate": rate(cell),
        "cell_failure_rate_ci95": wilson95(cell, n),
        "thesis_failures": thesis,
        "thesis_failure_rate": rate(thesis),
        "thesis_failure_rate_ci95": wilson95(thesis, n),
        "episodes_per_second": n / wall if wall > 0 and n else None,
        "episodes_run": n,
        "wall_time_s": wall,
        "jobs": cpus,
        "seed": first["seed"],
        "controller": first["controller"],
        "plant": first["plant"],
        "envelope": envelope,
        "ray": ray_info,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envelope", default="thesis", help="thesis, warehouse or an envelope TOML file")
    ap.add_argument("--count", type=int, required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--chunk", type=int, default=50, help="episodes per Ray task")
    ap.add_argument("--address", default="local", help="`local` (a private Ray here), `auto` or HOST:PORT of a cluster")
    ap.add_argument("--cpus", type=int, default=None, help="CPUs of the private Ray with --address local (default: all)")
    ap.add_argument("--out", default="out/ray-campaign")
    ap.add_argument("--controller", choices=["fmu", "native"], default="native", help="as `parcel-lift campaign --controller`")
    ap.add_argument("--fmu", default=str(ROOT / "target/fmu/parcel_lift_controller.fmu"), help="the FMU, at this path on every node")
    ap.add_argument("--plant", default="mujoco")
    ap.add_argument("--physics", choices=["accurate", "fast"], default=None, help="as `parcel-lift campaign --physics`")
    ap.add_argument("--bin", default=None, help="the parcel-lift binary, at this path on every node")
    args = ap.parse_args(argv)
    if args.count < 1 or args.chunk < 1:
        ap.error("--count and --chunk must be at least 1")
    binary = find_binary(args.bin)
    envelope_text = None
    if args.envelope not in BUILT_IN:
        try:
            envelope_text = Path(args.envelope).read_text()
        except OSError as e:
            ap.error(f"--envelope {args.envelope}: neither a built-in envelope ({', '.join(BUILT_IN)}) nor a readable file ({e})")
    fmu = str(Path(args.fmu).resolve()) if args.controller == "fmu" else None

    if args.address == "local":
        ray.init(num_cpus=args.cpus, include_dashboard=False, log_to_driver=False)
    else:
        ray.init(address=args.address, log_to_driver=False)
    cpus = int(ray.cluster_resources().get("CPU", 0))
    chunks = [(a, min(a + args.chunk, args.count)) for a in range(0, args.count, args.chunk)]
    wall = time.perf_counter()
    pending = [run_chunk.remote(binary, args.envelope, envelope_text, args.count, args.seed, a, b,
                                args.controller, fmu, args.plant, args.physics) for a, b in chunks]
    results, done = [], 0
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        for r in ray.get(ready):
            results.append(r)
            done += r["end"] - r["start"]
            print(f"ray_campaign: {done}/{args.count} episodes ({r['host']})", file=sys.stderr, flush=True)
    wall = time.perf_counter() - wall
    ray.shutdown()

    results.sort(key=lambda r: r["start"])
    table = pa.concat_tables([pq.read_table(pa.BufferReader(r["parquet"])) for r in results]).sort_by("index")
    if table.column("index").to_pylist() != list(range(args.count)):
        sys.exit("ray_campaign.py: the merged shards do not hold every index exactly once")
    envelopes = {json.dumps({k: v for k, v in r["summary"]["envelope"].items() if k != "source"}, sort_keys=True) for r in results}
    if len(envelopes) != 1:
        sys.exit("ray_campaign.py: the shards ran different envelopes")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, out / "episodes.parquet")
    lines = [r["csv"].splitlines() for r in results]
    header = lines[0][0]
    (out / "episodes.csv").write_text("\n".join([header] + [l for chunk in lines for l in chunk[1:]]) + "\n")
    hosts = sorted({r["host"] for r in results})
    ray_info = {"address": args.address, "chunk": args.chunk, "chunks": len(chunks), "cpus": cpus, "hosts": hosts}
    summary = summarize(table, results[0]["summary"], args.envelope, wall, cpus, ray_info)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    lo, hi = summary["failure_rate_ci95"]
    print(f"{summary['envelope']['name']}: {summary['count']} episodes, {summary['failures']} failed: "
          f"failure rate {100 * summary['failure_rate']:.2f} % (95 % Wilson [{100 * lo:.2f} %, {100 * hi:.2f} %]); "
          f"{summary['episodes_per_second']:.2f} episodes/s on {cpus} Ray CPUs ({len(chunks)} tasks)")
    print(f"wrote {out}/episodes.parquet, episodes.csv, summary.json")
    return summary


if __name__ == "__main__":
    main()

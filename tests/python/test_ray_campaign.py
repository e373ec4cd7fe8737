"""python/ray_campaign.py on a private local Ray (2 CPUs) against `parcel-lift campaign` run
locally: the same rows (every column but wall_time_s) and the same summary.

Run by `cargo xtask test`, which builds the release CLI first (PARCEL_LIFT_BIN). Uses the short
test envelope and the native controller, so that no FMU is needed on the Ray workers.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[2]
BIN = os.environ.get("PARCEL_LIFT_BIN", str(ROOT / "target/release/parcel-lift"))
SHORT = str(ROOT / "tests/data/campaign_short.toml")

sys.path.insert(0, str(ROOT / "python"))
import ray_campaign  # noqa: E402

SAME_IN_BOTH = ["count", "indices", "failures", "failure_rate", "failure_rate_ci95", "by_failure",
                "velocity_limit_exceeded", "cell_failures", "cell_failure_rate", "cell_failure_rate_ci95",
                "thesis_failures", "thesis_failure_rate", "thesis_failure_rate_ci95", "seed", "controller", "plant", "envelope"]


def test_ray_shards_merge_into_the_local_campaign(tmp_path):
    assert Path(BIN).is_file(), f"no {BIN}: `cargo build --release` (cargo xtask test does)"
    count, seed = 6, 4
    local = tmp_path / "local"
    subprocess.run([BIN, "campaign", "--envelope", SHORT, "--count", str(count), "--seed", str(seed), "--jobs", "2",
                    "--controller", "native", "--out", str(local)], check=True, capture_output=True)
    merged = tmp_path / "ray"
    summary = ray_campaign.main(["--envelope", SHORT, "--count", str(count), "--seed", str(seed), "--chunk", "2",
                                 "--address", "local", "--cpus", "2", "--controller", "native", "--bin", BIN,
                                 "--out", str(merged)])
    assert summary["ray"]["chunks"] == 3 and summary["ray"]["cpus"] == 2

    ours = pq.read_table(merged / "episodes.parquet")
    theirs = pq.read_table(local / "episodes.parquet")
    assert ours.schema == theirs.schema
    assert ours.column("index").to_pylist() == list(range(count))
    for name in ours.column_names:
        if name != "wall_time_s":
            # Bit for bit: NaN (an episode the controller refused) compares by its text.
            assert [repr(v) for v in ours.column(name).to_pylist()] == [repr(v) for v in theirs.column(name).to_pylist()], name

    def drop_wall(text):
        lines = [line.split(",") for line in text.splitlines()]
        k = lines[0].index("wall_time_s")
        return [f[:k] + f[k + 1:] for f in lines]

    assert drop_wall((merged / "episodes.csv").read_text()) == drop_wall((local / "episodes.csv").read_text())

    local_summary = json.loads((local / "summary.json").read_text())
    written = json.loads((merged / "summary.json").read_text())
    for key in SAME_IN_BOTH:
        assert written[key] == local_summary[key], key
    assert written["episodes_per_second"] > 0

"""Cost per step of the working tree against another revision of the code, timed alternately.

    python benchmarks/against_commit.py [--commit REV] [--runs 5] [--scene seed_column] [--cell-size 0.5]
                                        [--dt 0.008] [--t-end 1000] [--output-interval 10]

Checks the revision out into a temporary git worktree and runs `benchmarks/forward.py` of each
tree in turn (subprocesses, the same interpreter; the other tree's package is put first on
PYTHONPATH), `--runs` times each; prints each pair's us per step and their ratio, and the median
ratio.  Alternating the two trees makes a slow phase of a shared machine hit both alike, so the
ratio is the number to read.  The default revision is the last one with linear shape functions
only, the baseline of the GIMP step's cost.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def us_per_step(tree, args):
    env = dict(os.environ, PYTHONPATH=os.path.join(tree, "src"))
    out = subprocess.run([sys.executable, os.path.join(tree, "benchmarks", "forward.py"), *args], env=env,
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])["us_per_step"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--commit", default="53545a7")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--scene", default="seed_column")
    ap.add_argument("--t-end", type=float, default=1000.0)
    ap.add_argument("--dt", type=float, default=0.008)
    ap.add_argument("--cell-size", type=float, default=0.5)
    ap.add_argument("--output-interval", type=float, default=10.0)
    a = ap.parse_args()
    args = ["--scene", a.scene, "--t-end", str(a.t_end), "--dt", str(a.dt), "--repeat", "3",
            "--cell-size", str(a.cell_size), "--output-interval", str(a.output_interval)]
    with tempfile.TemporaryDirectory() as tmp:
        old = os.path.join(tmp, "old")
        subprocess.run(["git", "-C", ROOT, "worktree", "add", "--detach", old, a.commit], check=True,
                       capture_output=True)
        try:
            ratios = []
            for _ in range(a.runs):
                base = us_per_step(old, args)
                now = us_per_step(ROOT, args)
                ratios.append(now / base)
                print(json.dumps({"scene": a.scene, "commit_us_per_step": base, "now_us_per_step": now,
                                  "ratio": round(now / base, 3)}), flush=True)
            print(json.dumps({"median_ratio": round(statistics.median(ratios), 3), "min": round(min(ratios), 3),
                              "max": round(max(ratios), 3)}))
        finally:
            subprocess.run(["git", "-C", ROOT, "worktree", "remove", "--force", old], check=False, capture_output=True)


if __name__ == "__main__":
    main()

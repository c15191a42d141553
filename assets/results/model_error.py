#!/usr/bin/env python3
"""Where the outcome model's regret at a checkpoint comes from: its predicted impact against the
shot's real one, target by target, over the runs of an experiment.

    python3 assets/results/model_error.py FCPS OUT [METHOD]

FCPS is the fcps binary, OUT an experiment's output directory (`fcps experiment --out OUT`),
METHOD the method:settings of the runs to read (default outcome:tuned). For each run the learner
is loaded back with `fcps policy RUN --grid --json`, which recomputes the last checkpoint's
greedy launches (the script refuses a run where any differs from the saved ones) and gives the
predicted impact point and its latent sd per coordinate; the run file gives the impact the
noise-free evaluation shot made and its reward, and the run's oracle the best reward. Printed:
the mean regret; how much of it the targets whose impact the model got wrong by more than 1, 2,
3 and 5 m carry; how the errors compare with the predicted sd (for a calibrated isotropic
Gaussian the error is beyond 1.18, 2 and 3 sd for 50 %, 13.5 % and 1.1 % of the targets); and the
mean regret by a target's distance from the nearest hill centre, in units of that hill's
sqrt(spread) (the hills from `fcps world --world NAME --seed K`).
"""

import glob
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import tomllib


def main() -> int:
    # Quietly stop when the reader goes away (`| head`).
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    if len(sys.argv) not in (3, 4):
        usage = next(line for line in __doc__.splitlines() if "model_error.py" in line)
        print(f"usage: {usage.strip()}", file=sys.stderr)
        return 2
    fcps, out = sys.argv[1], sys.argv[2]
    method, _, settings = (sys.argv[3] if len(sys.argv) == 4 else "outcome:tuned").partition(":")
    rows = []
    read = 0
    runs = sorted(glob.glob(os.path.join(out, "runs", "*.json")))
    for path in runs:
        with open(path) as f:
            run = json.load(f)
        ident = run["identity"]
        if ident["method"] != method or (settings and ident["settings"] != settings):
            continue
        policy = subprocess.run(
            [fcps, "policy", path, "--grid", "--json"], capture_output=True, text=True
        )
        if policy.returncode != 0:
            print(f"{path}: fcps policy failed: {policy.stderr.strip()}", file=sys.stderr)
            return 1
        advice = json.loads(policy.stdout)
        if advice["differing_from_checkpoint"] != 0:
            print(f"{path}: the loaded learner's launches differ from the run's", file=sys.stderr)
            return 1
        world = subprocess.run(
            [fcps, "world", "--world", ident["world"], "--seed", str(ident["world_seed"])],
            capture_output=True,
            text=True,
        )
        if world.returncode != 0:
            print(f"{path}: fcps world failed: {world.stderr.strip()}", file=sys.stderr)
            return 1
        hills = tomllib.loads(world.stdout)["hills"].get("hill", [])
        result = run["result"]
        if not result["checkpoints"]:
            print(f"{path}: no checkpoint", file=sys.stderr)
            return 1
        last = result["checkpoints"][-1]
        sizes = {
            len(advice["advice"]),
            len(last["impacts_in_world"]),
            len(last["rewards"]),
            len(result["oracle"]),
        }
        if len(sizes) != 1:
            print(f"{path}: the grid, its impacts, rewards and oracle differ in length", file=sys.stderr)
            return 1
        read += 1
        for a, impact, reward, best in zip(
            advice["advice"], last["impacts_in_world"], last["rewards"], result["oracle"]
        ):
            if a["target"] != best["target"] or "impact_m" not in a:
                print(f"{path}: no predicted impact for {a['target']}", file=sys.stderr)
                return 1
            error = math.hypot(impact[0] - a["impact_m"][0], impact[1] - a["impact_m"][1])
            t = a["target"]
            near = min(
                (
                    math.hypot(t["x_m"] - h["x_m"], t["y_m"] - h["y_m"]) / math.sqrt(h["spread_m2"])
                    for h in hills
                ),
                default=math.inf,
            )
            rows.append((best["reward"] - reward, error, a["impact_sd_m"], near))
    if not rows:
        print(f"no {method}:{settings} runs under {out}/runs", file=sys.stderr)
        return 1
    total = sum(r[0] for r in rows)
    n = len(rows)
    print(f"{n} grid targets in {read} runs, mean regret {total / n:.4f}")
    print("| model error | targets | share of the regret | of them beyond 3 sd |")
    print("|---|---|---|---|")
    for m in (1, 2, 3, 5):
        sel = [r for r in rows if r[1] > m]
        beyond = sum(1 for r in sel if r[1] > 3 * r[2])
        print(f"| > {m} m | {len(sel)} | {sum(r[0] for r in sel) / total:.3f} | {beyond} |")
    ratio = [r[1] / r[2] if r[2] > 0 else math.inf for r in rows]
    for k, calibrated in ((1.18, 0.5), (2.0, 0.135), (3.0, 0.011)):
        frac = sum(1 for z in ratio if z > k) / n
        print(f"error beyond {k} predicted sd: {frac:.3f} of the targets (calibrated: {calibrated})")
    print(
        f"median error {statistics.median(r[1] for r in rows):.3f} m, "
        f"median predicted sd {statistics.median(r[2] for r in rows):.3f} m"
    )
    rest = sum(r[0] for r in rows if r[1] <= 2) / n
    print(f"mean regret with the targets of error > 2 m counted as 0: {rest:.4f}")
    for lo, hi in ((0, 1), (1, 2), (2, math.inf)):
        sel = [r[0] for r in rows if lo <= r[3] < hi]
        if sel:
            print(
                f"targets {lo} to {hi} sqrt(spread) from the nearest hill centre: {len(sel)}, "
                f"mean regret {sum(sel) / len(sel):.4f}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())

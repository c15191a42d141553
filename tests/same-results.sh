#!/usr/bin/env bash
# Same results before and after a change that should not move them (a refactor).
#
#   tests/same-results.sh [BASE]      # BASE: a git revision, default HEAD
#
# Builds BASE (in a temporary git worktree) and the work tree as it is, then runs with each:
# - the main run, every registered method under every setting it supports, paper world 3, 100
#   episodes, rapier, oracle on (`fcps --world random --seed 3 --method M --settings S`);
# - the quick preset (`fcps experiment --preset quick`).
# and compares the files bit for bit: result.json, episodes.csv, checkpoints.csv and the cached
# oracles of every main run; the quick preset's curves.csv, summary.md, its oracles and every
# run's result file (its identity and the run; fields added beside them are compared through
# what summary.md shows of them). Only what a build cannot share is taken out first: wall-clock
# times, and the provenance block (commit and dirty flag) of result files. Exit status 0 when
# everything matches, 1 with the differing files listed otherwise (SAME_RESULTS_SHOW=1: with the first lines of each diff;
# SAME_RESULTS_KEEP=1: the outputs are kept).
#
# The work tree builds in CARGO_TARGET_DIR (default: ~/.cache/fcps-target), the base in a target
# directory of its own beside it (CARGO_TARGET_DIR-base): two checkouts of one package in one
# target directory share cargo's build units, and the second build can be taken as fresh with
# the first one's binary. The first run builds the dependencies there once. Needs git, cargo and
# python3 (for the JSON normalisation).
set -euo pipefail
top=$(git -C "$(dirname "$0")" rev-parse --show-toplevel 2>/dev/null || git rev-parse --show-toplevel)
cd "$top"
base=${1:-HEAD}
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/fcps-target}"
export CARGO_TERM_COLOR=never
work=$(mktemp -d "${TMPDIR:-/tmp}/fcps-same-results.XXXXXX")
# The base is checked out at a fixed place, so that cargo reuses its build the next time.
base_src="${TMPDIR:-/tmp}/fcps-same-results-base"
cleanup() {
  git worktree remove --force "$base_src" >/dev/null 2>&1 || true
  if [ -n "${SAME_RESULTS_KEEP:-}" ]; then echo "outputs kept in $work"; else rm -rf "$work"; fi
}
trap cleanup EXIT

build() { # build SRC_DIR TARGET_DIR OUT_BINARY
  (cd "$1" && CARGO_TARGET_DIR="$2" cargo build --release --locked --quiet --bin fcps)
  cp "$2/release/fcps" "$3"
}
git worktree remove --force "$base_src" >/dev/null 2>&1 || rm -rf "$base_src"
git worktree prune
git worktree add --quiet --detach "$base_src" "$base"
echo "building $base ($(git rev-parse --short "$base"))"
build "$base_src" "$CARGO_TARGET_DIR-base" "$work/fcps-base"
echo "building the work tree"
build "$top" "$CARGO_TARGET_DIR" "$work/fcps-new"

# Methods and settings from the new build's own short help (every value --method / --settings
# take).
values() { # values FLAG
  "$work/fcps-new" -h | python3 -c '
import re, sys
flag = sys.argv[1]
text = sys.stdin.read()
m = re.search(r"--" + flag + r" <[A-Z_]+>.*?\[possible values: ([^\]]+)\]", text, re.S)
print(" ".join(v.strip() for v in m.group(1).split(",")) if m else "")
' "$1"
}
methods=$(values method)
settings=$(values settings)
[ -n "$methods" ] && [ -n "$settings" ] || { echo "could not read --method / --settings values from --help"; exit 2; }

run_all() { # run_all BINARY OUT_DIR
  local bin=$1 out=$2 m s
  mkdir -p "$out"
  for m in $methods; do
    for s in $settings; do
      if "$bin" --world random --seed 3 --method "$m" --settings "$s" --episodes 100 \
          --out "$out/main" --quiet --no-record > "$out/main-$m-$s.txt" 2> "$out/main-$m-$s.err"; then
        :
      else
        echo "(exit $?)" >> "$out/main-$m-$s.txt"
      fi
    done
  done
  "$bin" experiment --preset quick --out "$out/quick" --quiet > "$out/quick.txt" 2>&1 || echo "(exit $?)" >> "$out/quick.txt"
}
echo "running with the base build"
run_all "$work/fcps-base" "$work/a"
echo "running with the new build"
run_all "$work/fcps-new" "$work/b"

# Normalise what a build cannot share: wall times and provenance.
python3 - "$work/a" "$work/b" <<'PY'
import json, os, re, sys
def norm(path, root):
    data = open(path, "rb").read().replace(root.encode(), b"OUT")
    if path.endswith(".json"):
        obj = json.loads(data)
        if "/runs/" in path and isinstance(obj, dict):
            # An experiment's result file: the run itself and its identity (a layout may gain
            # fields beside them; what they sum to is compared through summary.md).
            obj = {k: obj.get(k) for k in ("schema_version", "identity", "result")}
        def strip(o):
            if isinstance(o, dict):
                return {k: strip(v) for k, v in o.items() if k not in ("wall_secs", "phase_secs", "learner_cpu_secs", "provenance")}
            if isinstance(o, list):
                return [strip(v) for v in o]
            return o
        # Floats keep their text: compare the re-serialised values with Python's shortest repr.
        return json.dumps(strip(obj), sort_keys=True).encode()
    text = data.decode(errors="replace")
    if path.endswith("curves.csv"):
        # The learner's CPU-seconds at each checkpoint: measured, not computed.
        rows = [l.split(",") for l in text.splitlines()]
        if rows and "learner_cpu_secs" in rows[0]:
            c = rows[0].index("learner_cpu_secs")
            text = "\n".join(",".join(r[:c] + ["-"] + r[c + 1:]) for r in rows)
    if path.endswith(("summary.md", ".txt")):
        # The last column of the summary table (printed too) is summed wall time; the sections on
        # where the time went and on regret against compute are measured times throughout.
        kept, timed = [], False
        for l in text.splitlines():
            if l.startswith("## "):
                timed = l.startswith(("## Where the time goes", "## Regret against compute"))
                kept.append(l)
            elif not timed:
                kept.append(re.sub(r"\| [0-9.]+ \|$", "| - |", l))
        text = "\n".join(kept)
    if path.endswith(".txt"):
        text = re.sub(r"in [0-9.]+ s", "in - s", text)
    return text.encode()
a, b = sys.argv[1], sys.argv[2]
# An oracle cache is named by a hash of what it was solved for, the build included, so two builds
# name the same oracle differently: caches are matched by world, seed and physics, not by hash.
def key(rel):
    return re.sub(r"^(.*/oracle/.*)-[0-9a-f]{16}\.json$", r"\1.json", rel)
files = {}
for root in (a, b):
    for d, _, names in os.walk(root):
        for n in names:
            rel = os.path.relpath(os.path.join(d, n), root)
            if rel.endswith((".png", ".svg", ".err")):
                continue  # plots embed no numbers the csv lacks; stderr carries progress text
            files.setdefault(key(rel), {})[root] = rel
bad = []
for k in sorted(files):
    rel = k
    pa = os.path.join(a, files[k].get(a, k))
    pb = os.path.join(b, files[k].get(b, k))
    if not (os.path.exists(pa) and os.path.exists(pb)):
        bad.append(f"{rel}: only in {'base' if os.path.exists(pa) else 'new'}")
    elif norm(pa, a) != norm(pb, b):
        bad.append(f"{rel}: differs")
        if os.environ.get("SAME_RESULTS_SHOW"):
            import difflib
            x = norm(pa, a).decode(errors="replace").splitlines()
            y = norm(pb, b).decode(errors="replace").splitlines()
            bad.extend("    " + l for l in list(difflib.unified_diff(x, y, lineterm=""))[:40])
print(f"compared {len(files)} files")
for line in bad:
    print("  " + line)
if bad:
    print("DIFFERENT")
    sys.exit(1)
print("SAME: every file matches")
PY

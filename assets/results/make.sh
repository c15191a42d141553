#!/usr/bin/env bash
# Regenerates the README's "Results" from one build of a clean checkout: the paper preset on 50
# worlds with rapier physics — the passive arms and the outcome model at 400 episodes, the active
# arms beside the passive ones at the paper's 100 — and 10 worlds × 5 repeats for the spread
# within worlds. Each experiment's report (figures, tables) is copied under assets/results/, with
# the commit, the commands and their wall times in assets/results/BUILD.md.
#
#   assets/results/make.sh            # the published run (about 2.5 h on a 2-core machine)
#   assets/results/make.sh --smoke    # the same steps on 2 worlds and a few episodes, into
#                                     # runs/results-smoke, nothing copied (checks the script)
set -euo pipefail
cd "$(dirname "$0")/../.."
smoke=false
if [ "${1:-}" = "--smoke" ]; then smoke=true; fi

if ! $smoke && [ -n "$(git status --porcelain --untracked-files=no)" ]; then
  echo "the tree has uncommitted changes: the published results come from a commit" >&2
  exit 2
fi
commit=$(git rev-parse HEAD)
target="${CARGO_TARGET_DIR:-target}"
cargo build --release --locked
if $smoke; then
  out=runs/results-smoke
  scale=(--worlds 2)
  long=(--episodes 20)
  short=(--episodes 20)
  repeats=(--worlds 2 --repeats 2)
else
  out=runs/results
  scale=()
  long=()
  short=(--episodes 100)
  repeats=(--worlds 10 --repeats 5)
fi
if [ -e "$out" ]; then
  echo "$out exists: move it away first (a result is never overwritten)" >&2
  exit 2
fi
mkdir -p "$out"
# The binary of this commit, copied: a rebuild during the run cannot swap it.
bin="$out/fcps-${commit:0:12}"
cp "$target/release/fcps" "$bin"

log="$out/BUILD.md"
{
  echo "# The build and the commands behind these results"
  echo
  echo "- commit \`$commit\`$($smoke && echo ' (smoke run: not published)')"
  echo "- $(rustc --version)"
  echo "- machine: $(nproc) cores; started $(date -u +%Y-%m-%dT%H:%MZ)"
  echo
  echo "| step | command | wall |"
  echo "|---|---|---|"
} >"$log"

step() {
  local name=$1
  shift
  local t0 t1
  t0=$(date +%s)
  "$bin" experiment --preset paper --threads 2 --quiet --out "$out/$name" "$@"
  t1=$(date +%s)
  local secs=$((t1 - t0))
  echo "| $name | \`fcps experiment --preset paper --threads 2 --out $name $*\` | $((secs / 60)) min $((secs % 60)) s |" >>"$log"
}

passive=bocps:authors,bocps:tuned,fcps:authors,fcps:tuned,outcome:tuned,outcome:fixed
active=fcps:authors,fcps:tuned,bocps:authors,bocps:tuned,fcps-active:authors,fcps-active:tuned,aces:authors,aces:tuned

step passive-400 "${scale[@]}" "${long[@]}" --methods "$passive"
# The worlds' oracles are the same for every step: computed once.
for d in active-100 repeats; do
  mkdir -p "$out/$d"
  cp -r "$out/passive-400/oracle" "$out/$d/"
done
# The cheap steps first: the active arms are two thirds of the time.
step repeats "${repeats[@]}" "${long[@]}" --methods fcps:authors,bocps:authors,outcome:tuned
step active-100 "${scale[@]}" "${short[@]}" --methods "$active"
echo >>"$log"
echo "finished $(date -u +%Y-%m-%dT%H:%MZ)" >>"$log"

if $smoke; then
  echo "smoke run done: $out"
  exit 0
fi
for d in passive-400 active-100 repeats; do
  mkdir -p "assets/results/$d"
  for f in curves.csv summary.md regret_map.md curves.png curves.svg compute.png compute.svg \
    regret_map.png regret_map.svg; do
    if [ -f "$out/$d/$f" ]; then cp "$out/$d/$f" "assets/results/$d/"; fi
  done
done
cp "$log" assets/results/BUILD.md
echo "results copied under assets/results/ (commit $commit)"

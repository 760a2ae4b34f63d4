#!/usr/bin/env bash
# The presets' time per view (issue 16: the default preset's dense stages at most 1 s per 640x480 view on 2
# cores): mvs2-pipeline on templeSparseRing (16 views of 640x480) with its exact cameras, at --quality fast,
# default and high and at default without the photometric refinement (default_norefine, the network alone: the
# baseline of the same run), each REPEATS times in turn so that a change of load shows as a spread. Prints the
# depth and fusion stages per view, the refinement's share and the ratio to default_norefine.
#
# Usage: bench/run_preset_timing.sh [--docs docs/BENCHMARKS.md] [--repeats N]
# Environment: MVS2_BUILD_DIR (default build/), MVS2_DATA (default ../shared/data), MVS2_THREADS (default 2).
# About 5 minutes on 2 quiet cores; run it on a quiet machine (it says the load it saw).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=bench/lib.sh
source "$root/bench/lib.sh"
build="${MVS2_BUILD_DIR:-$root/build}"
data="${MVS2_DATA:-$root/../shared/data}"
threads="${MVS2_THREADS:-2}"
docs=""
repeats=2
while [ $# -gt 0 ]; do
  case "$1" in
    --docs) docs="$2"; shift 2 ;;
    --repeats) repeats="$2"; shift 2 ;;
    *) echo "run_preset_timing: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
pipeline="$build/pipelines/mvs2-pipeline"
tools="$build/bench/scene_tools"
for exe in "$pipeline" "$tools"; do
  [ -x "$exe" ] || { echo "run_preset_timing: $exe not found: build mvs2-pipeline and scene_tools" >&2; exit 1; }
done
middlebury_scene temple "$data"
[ -d "$scene_dir" ] || { echo "run_preset_timing: $scene_dir not found (the shared data): skipped"; exit 0; }
work="$(mktemp -d "${TMPDIR:-/tmp}/mvs2-preset-timing.XXXXXX")"
trap 'rm -rf "$work"' EXIT
"$tools" middlebury_model "$scene_dir/$scene_par" 640 480 "$work/cameras" > /dev/null
views="$(find "$scene_dir" -maxdepth 1 -name '*.png' | wc -l)"
configs="fast default high default_norefine"
declare -A depth fusion refine
loads=()
for rep in $(seq 1 "$repeats"); do
  for config in $configs; do
    flags="--quality $config"
    [ "$config" = default_norefine ] && flags="--quality default --refine_views 0"
    loads+=("$(cut -d' ' -f1 /proc/loadavg)")
    log="$work/$config-$rep.log"
    # shellcheck disable=SC2086
    "$pipeline" "$scene_dir" "$work/$config-$rep" --sparse "$work/cameras" --threads "$threads" $flags > "$log" 2>&1 ||
      { cat "$log"; echo "run_preset_timing: the pipeline failed ($config)" >&2; exit 1; }
    depth[$config]+=" $(seconds_of "$(stage_time "$log" depth)")"
    fusion[$config]+=" $(seconds_of "$(stage_time "$log" fusion)")"
    refine[$config]+=" $(grep -o 'refinement moved.* in [0-9.]* s' "$log" | sed -E 's/.* in ([0-9.]+) s/\1/' || echo 0)"
    rm -rf "$work/$config-$rep"
    echo "run_preset_timing: run $rep, $config: depth ${depth[$config]##* } s, fusion ${fusion[$config]##* } s"
  done
done

mean() { awk -v n="$views" '{ s = 0; for (i = 1; i <= NF; i++) s += $i; printf "%.3f", s / NF / n }' <<< "$1"; }
each() { awk -v n="$views" '{ for (i = 1; i <= NF; i++) printf "%s%.2f", (i > 1 ? ", " : ""), $i / n }' <<< "$1"; }
base="$(awk -v a="$(mean "${depth[default_norefine]}")" -v b="$(mean "${fusion[default_norefine]}")" 'BEGIN { print a + b }')"
rows=()
for config in $configs; do
  total="$(awk -v a="$(mean "${depth[$config]}")" -v b="$(mean "${fusion[$config]}")" 'BEGIN { print a + b }')"
  share="-"
  [ "$config" != default_norefine ] && share="$(mean "${refine[$config]}" | awk '{ printf "%.2f", $1 }')"
  rows+=("| $config | $(each "${depth[$config]}") | $share | $(mean "${fusion[$config]}" | awk '{ printf "%.3f", $1 }') | $(awk -v t="$total" 'BEGIN { printf "%.2f", t }') | $(awk -v t="$total" -v b="$base" 'BEGIN { printf "%.2fx", t / b }') |")
done
section="$(
  echo "## Quality: the presets' time per view (issue 16)"
  echo
  echo "Machine: $(machine_description); date $(date +%Y-%m-%d); command \`bench/run_preset_timing.sh${docs:+ --docs $docs}\`"
  echo "(MVS2_THREADS=$threads, default weights; load average at each run's start: ${loads[*]})."
  echo "templeSparseRing ($views views of 640x480) with its exact cameras, each preset $repeats times in turn; the ratio is to"
  echo "\`default_norefine\` (\`--quality default --refine_views 0\`, the network alone) of the same run."
  echo
  echo "| preset | depth s / view (each run) | of it the refinement | fusion s / view | dense stages s / view | against default_norefine |"
  echo "|---|---|---|---|---|---|"
  printf '%s\n' "${rows[@]}"
)"
echo
echo "$section"
if [ -n "$docs" ]; then
  replace_docs_section "$docs" "## Quality: the presets' time per view (issue 16)" "$section"
  echo "run_preset_timing: wrote the section to $docs"
fi

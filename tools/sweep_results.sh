#!/usr/bin/env bash
# A sweep's finished jobs, kept in git so that a sweep longer than one machine's life resumes on a
# fresh checkout: `save` copies each finished job's small files (job.json, result.json, eval_*.json;
# not the training folder) from out/sweeps/NAME/jobs into docs/results/sweeps/NAME/jobs;
# `restore` copies them back, and `sweep run` then skips those jobs (a job with a result.json is
# done). `report docs/results/sweeps/NAME` reads the saved copy directly. The training folder is
# not kept: a restored job whose spec later changes its evaluations trains again (to the same
# bits) before it runs them.
#
#   tools/sweep_results.sh save safe-return
#   tools/sweep_results.sh restore safe-return
set -euo pipefail
cd "$(dirname "$0")/.."
mode="${1:?save|restore}"; name="${2:?sweep name}"
live="out/sweeps/$name/jobs"; kept="docs/results/sweeps/$name/jobs"
case "$mode" in
  save)
    n=0
    for job in "$live"/*/; do
      [ -f "$job/result.json" ] || continue
      dest="$kept/$(basename "$job")"; mkdir -p "$dest"
      cp "$job"/job.json "$job"/result.json "$dest"/
      cp "$job"/eval_*.json "$dest"/ 2>/dev/null || true
      n=$((n + 1))
    done
    echo "$n finished job(s) of $name saved under $kept";;
  restore)
    n=0
    for job in "$kept"/*/; do
      [ -f "$job/result.json" ] || continue
      dest="$live/$(basename "$job")"
      [ -f "$dest/result.json" ] && continue
      mkdir -p "$dest"; cp "$job"/*.json "$dest"/; n=$((n + 1))
    done
    echo "$n job(s) of $name restored into $live";;
  *) echo "usage: $0 save|restore NAME" >&2; exit 2;;
esac

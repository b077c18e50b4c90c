#!/usr/bin/env bash
# Whether two builds train to the same bits: the same short runs (the shielded Swimmer crediting
# either action, HalfCheetah and the Ant through the shield, PID-Lagrangian MAPPO on the Hopper,
# MAPPO-Lagrangian on the Humanoid) with each, their policy, checkpoint and predictor compared
# byte for byte. Buffer D is left out: a build may add a column to it. What a sweep moves onto
# a newer build is checked this way first (tools/background.sh says which stage runs on which).
# Writes docs/results/builds/<old>-vs-<new>.json.
#
#   tools/same_bits.sh OLD_BIN NEW_BIN
set -euo pipefail
cd "$(dirname "$0")/.."
old=$1; new=$2
name() { basename "$1" | sed 's/^deepsafempc-//'; }
out=docs/results/builds; mkdir -p "$out"
scratch=$(mktemp -d); trap 'rm -rf "$scratch"' EXIT
runs=(
  "swimmer-shielded --task swimmer-2x1 --shield --refit-every 2 --correction-penalty 0.05 --steps 60000 --seed 5"
  "swimmer-shielded-applied --task swimmer-2x1 --shield --refit-every 2 --correction-penalty 0.5 --credited-action applied --steps 60000 --seed 6"
  "halfcheetah-shielded --task halfcheetah-2x3 --shield --steps 30000 --seed 7"
  "ant-shielded --task ant-2x4 --shield --horizon 2 --steps 20000 --seed 8"
  "hopper-pid-lagrangian --task hopper-3x1 --pid-lagrangian --steps 20000 --seed 9"
  "humanoid-lagrangian --task humanoid-9-8 --lagrangian --steps 10000 --seed 10"
)
rows=()
for r in "${runs[@]}"; do
  label=${r%% *}; args=${r#* }
  for b in old new; do
    bin=$old; [ "$b" = new ] && bin=$new
    # shellcheck disable=SC2086
    "$bin" train $args --out "$scratch/$label-$b" > "$scratch/$label-$b.log" 2>&1 \
      || { echo "$label: $bin train $args failed:" >&2; tail -3 "$scratch/$label-$b.log" >&2; exit 1; }
  done
  for f in policy checkpoint predictor; do
    # A file either build writes is compared (a missing one differs).
    [ -f "$scratch/$label-old/$f.safetensors" ] || [ -f "$scratch/$label-new/$f.safetensors" ] || continue
    same=false; cmp -s "$scratch/$label-old/$f.safetensors" "$scratch/$label-new/$f.safetensors" && same=true
    rows+=("{\"run\": \"$label\", \"args\": \"train $args\", \"file\": \"$f.safetensors\", \"identical\": $same}")
  done
done
file="$out/$(name "$old")-vs-$(name "$new").json"
{
  printf '{"command": "tools/same_bits.sh %s %s", "old": "%s", "new": "%s", "date": "%s", "files": [\n' \
    "$old" "$new" "$(name "$old")" "$(name "$new")" "$(date -u +%F)"
  (IFS=$',\n'; printf '%s\n' "${rows[*]}")
  printf ']}\n'
} > "$file"
python3 -m json.tool "$file" > /dev/null
python3 - "$file" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
bad = [f"{x['run']} {x['file']}" for x in r["files"] if not x["identical"]]
print(f"{len(r['files'])} files compared, {len(bad)} differ" + (": " + ", ".join(bad) if bad else ""))
sys.exit(1 if bad or not r["files"] else 0)
PY

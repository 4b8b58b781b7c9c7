#!/usr/bin/env bash
#SBATCH --job-name=thorgrasp-merge
# Merges the SHARDS shard folders OUT/shard_0 .. OUT/shard_(SHARDS-1) of a campaign into OUT/all
# (summary.json, episodes.csv, episodes/). Submitted by tools/slurm_campaign.sh after the array.
set -euo pipefail
: "${THORGRASP:?}" "${SHARDS:?}" "${OUT:?}"
shards=()
for ((k = 0; k < SHARDS; ++k)); do shards+=("$OUT/shard_$k"); done
exec "$THORGRASP" merge "${shards[@]}" --out "$OUT/all"

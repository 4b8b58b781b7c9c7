#!/usr/bin/env bash
# A thorgrasp stress campaign on a Slurm cluster: a job array with one shard per task, then a merge
# job that runs when every task has succeeded.
#   tools/slurm_campaign.sh SCENE EPISODES SHARDS OUT [stress options...]
# e.g. tools/slurm_campaign.sh scenes/pringles_push.json 200 10 /shared/campaigns/pringles --first-seed 1
# writes OUT/shard_K/ per task, OUT/all/ (the merged campaign), OUT/slurm/*.out (the jobs' output),
# and prints the two job ids: ARRAY MERGE. A task that dies can be requeued (or the script run again
# with the same arguments): each task resumes its shard. THORGRASP names the executable (default:
# build/thorgrasp of this checkout; it must be reachable from every node, as must SCENE and OUT);
# SBATCH_OPTIONS go to both sbatch calls (partition, account, time limit, --cpus-per-task, ...).
set -euo pipefail
if [ $# -lt 4 ]; then
  echo "usage: $0 SCENE EPISODES SHARDS OUT [stress options...]" >&2
  exit 2
fi
here=$(cd "$(dirname "$0")" && pwd)
scene=$(realpath "$1")
episodes=$2
shards=$3
out=$(realpath -m "$4")
shift 4
thorgrasp=$(realpath "${THORGRASP:-$here/../build/thorgrasp}")
mkdir -p "$out/slurm"
export THORGRASP="$thorgrasp" SCENE="$scene" EPISODES="$episodes" SHARDS="$shards" OUT="$out" STRESS_OPTIONS="$*"
# shellcheck disable=SC2086  # SBATCH_OPTIONS is a list of options
array=$(sbatch --parsable ${SBATCH_OPTIONS:-} --export=ALL --array="0-$((shards - 1))" \
  --output="$out/slurm/shard_%a.out" "$here/slurm/stress_shard.sbatch")
array=${array%%;*}
# shellcheck disable=SC2086
merge=$(sbatch --parsable ${SBATCH_OPTIONS:-} --export=ALL --dependency="afterok:$array" \
  --output="$out/slurm/merge.out" "$here/slurm/merge.sbatch")
echo "${array} ${merge%%;*}"

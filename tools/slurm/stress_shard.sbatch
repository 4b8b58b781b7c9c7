#!/usr/bin/env bash
#SBATCH --job-name=thorgrasp-stress
# One shard of a thorgrasp stress campaign: array task K of a SHARDS-task array runs shard
# K/SHARDS into OUT/shard_K, resuming what an earlier (killed, preempted, requeued) run of the
# task left there. Submitted by tools/slurm_campaign.sh, which sets the variables below.
#   THORGRASP  the thorgrasp executable          SCENE     the scene file
#   EPISODES   episodes of the whole campaign    SHARDS    tasks of the array
#   OUT        the campaign's folder              JOBS      episodes at a time per task (default: the task's CPUs)
#   STRESS_OPTIONS  more options for stress (--first-seed, --duration, --no-randomize, ...)
set -euo pipefail
: "${THORGRASP:?}" "${SCENE:?}" "${EPISODES:?}" "${SHARDS:?}" "${OUT:?}" "${SLURM_ARRAY_TASK_ID:?run as a Slurm array task}"
# shellcheck disable=SC2086  # STRESS_OPTIONS is a list of options
exec "$THORGRASP" stress "$SCENE" --episodes "$EPISODES" --shard "$SLURM_ARRAY_TASK_ID/$SHARDS" \
  --out "$OUT/shard_$SLURM_ARRAY_TASK_ID" --resume --jobs "${JOBS:-${SLURM_CPUS_PER_TASK:-1}}" --quiet ${STRESS_OPTIONS:-}

#!/usr/bin/env bash
# A stand-in for Slurm's `sbatch`, for testing scripts/slurm-sweep.sh end to end on one
# machine (tests/cli/experiments_cli.rs puts it on PATH as `sbatch`). It runs each job at once and
# to completion, as Slurm would once resources are free: a job array (`--array=A-B`) runs its
# tasks one after another with SLURM_ARRAY_TASK_ID set, output to `--output` (`%a` = task id,
# `%j` = job id); `--dependency=afterok:ID` runs only if job ID succeeded (every task of an
# array), otherwise the job is cancelled (exit 1, as a never-satisfiable dependency). Prints
# the job id (`--parsable`). State (next id, succeeded jobs) lives in $SBATCH_LOCAL_STATE.
# Options it does not model (--partition, --time, --cpus-per-task, --job-name) are accepted
# and ignored.
set -euo pipefail
state="${SBATCH_LOCAL_STATE:?set SBATCH_LOCAL_STATE to a directory}"
mkdir -p "$state"
array="" wrap="" output="" dependency=""
for a in "$@"; do
  case "$a" in
    --array=*) array="${a#--array=}" ;;
    --wrap=*) wrap="${a#--wrap=}" ;;
    --output=*) output="${a#--output=}" ;;
    --dependency=*) dependency="${a#--dependency=}" ;;
    --parsable | --job-name=* | --cpus-per-task=* | --partition=* | --time=*) ;;
    *) echo "sbatch-local: unsupported argument $a" >&2; exit 2 ;;
  esac
done
[[ -n "$wrap" ]] || { echo "sbatch-local: only --wrap jobs are supported" >&2; exit 2; }
id=$(( $(cat "$state/next-id" 2>/dev/null || echo 1000) + 1 ))
echo "$id" > "$state/next-id"
if [[ -n "$dependency" ]]; then
  dep="${dependency#afterok:}"
  if [[ ! -e "$state/$dep.ok" ]]; then
    echo "sbatch-local: job $id cancelled: dependency $dependency not satisfied" >&2
    echo "$id"
    exit 0
  fi
fi
run() { # task-id output-file
  local out="${output:-slurm-%j.out}"
  out="${out//%a/$1}"; out="${out//%j/$id}"
  SLURM_JOB_ID="$id" SLURM_ARRAY_TASK_ID="$1" bash -c "$wrap" > "$out" 2>&1
}
ok=1
if [[ -n "$array" ]]; then
  for k in $(seq "${array%-*}" "${array#*-}"); do run "$k" || ok=0; done
else
  run "" || ok=0
fi
[[ $ok == 1 ]] && touch "$state/$id.ok"
echo "$id"

#!/usr/bin/env bash
# The reference table (docs/reference.md): every built-in optimizer, the single-task ablation of
# MorphVAE-H, the six robot tasks, seeds 0-4, 1000 evaluations per run and task, under one
# protocol. Every step is a `bench run` into one store, so running this again resumes it where it
# stopped (finished runs are not repeated).
#
#   bash scripts/reference.sh STORE [PROTOCOL] [-- BENCH RUN OPTIONS ...]
#
#   bash scripts/reference.sh reference.sqlite                       # sine, all cores here
#   bash scripts/reference.sh reference.sqlite ars -- --executor ray:127.0.0.1:6379
#
# Seeds 0-2 of MorphVAE-H, MorphVAE-B and random search come first (issue 20's acceptance
# compares them), then every optimizer's remaining runs, then the ablation (MorphVAE-H on one
# task at a time).
set -euo pipefail
if [[ $# -lt 1 || "$1" == -* ]]; then
    echo "usage: bash scripts/reference.sh STORE [PROTOCOL] [-- BENCH RUN OPTIONS ...]" >&2
    exit 2
fi
STORE=$1
shift
PROTOCOL=sine
if [[ $# -gt 0 && "$1" != "--" ]]; then
    PROTOCOL=$1
    shift
fi
if [[ $# -gt 0 && "$1" == "--" ]]; then
    shift
fi
SEEDS=(0 1 2 3 4)
TASKS=(Carrier-v0 Catcher-v0 Climber-v0 Pusher-v0 UpStepper-v0 Walker-v0)
EACH=(--budget 1000 --protocol "$PROTOCOL" --store "$STORE" "$@")
COMMON=(--seed "${SEEDS[@]}" "${EACH[@]}")

bench run --optimizer morphvae-h morphvae-b random --task all --seed 0 1 2 "${EACH[@]}"
bench run --optimizer morphvae-h morphvae-b random ga bo cppn-neat se robogan aiea rfea --task all "${COMMON[@]}"
for task in "${TASKS[@]}"; do
    bench run --optimizer morphvae-h --task "$task" "${COMMON[@]}"
done

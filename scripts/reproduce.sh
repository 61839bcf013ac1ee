#!/usr/bin/env bash
# Reproduce one Table 1 row: render, train, evaluate against the same-time classic shaders, report.
# Usage: scripts/reproduce.sh EFFECT PROFILE
#   quick: minutes on 2 cores, to try the whole job (its networks are far from trained)
#   cpu:   at most about two hours on 2 cores
#   paper: the paper's sizes, for a GPU or a cluster
# Every step resumes: rerun the same command after an interruption.
set -euo pipefail

# One function, read whole before it runs: bash reads a script as it goes, so an editor saving
# this file in place during a two-hour run would otherwise run whatever lands at its offset
# (and `exit` on the same line stops it reading on once main returns).
main() {
    local effect profile dsgen data run holdout steps render train extra recipe
    effect=${1:?usage: reproduce.sh EFFECT quick|cpu|paper}
    profile=${2:-cpu}
    dsgen=${DSGEN:-.venv/bin/dsgen}
    data=${DATA:-data/reproduce/$profile/$effect}
    run=${RUN:-data/reproduce/$profile/runs/$effect}
    holdout=${HOLDOUT:-data/reproduce/$profile/holdout/$effect}

    case "$profile" in
    quick)  # 10 train scenes x 8 views at 128 px, 300 steps
        render=(--views 8 --test-views 4 --res 128 --spp 32 --test-spp 128 --shard-size 4)
        train=(--steps 300 --batch-size 8)
        ;;
    cpu)  # 10 train scenes x 50 views at 256 px, 256-spp test references; steps fit two hours:
        # ao and aa (u0 8) 64 k, the u0-16 networks, 2 to 3 times slower per step, 32 k; dof's
        # 26 k (4 steps/s on 2 cores after an 11-min render); multi's 20 k (3.3 to 4.9
        # steps/s, its 14 input channels, after a 10- to 12-min render); ibl's per-pixel
        # u0-300 network 12 k (2.2 steps/s in fp32 on 2 cores: 300 features a pixel); gi at
        # u0 8, 6 levels, lr 0.0003, 60 k: over u0 16's SSIM at about a quarter to half its
        # frame time, 92 min on an AVX2 EPYC (val 0.718 against 0.711 at 40 k; at 40 k 0.705
        # at 5 levels, 126 px of reach, and 0.708 at 7; 6 levels see 254 px)
        render=(--views 50 --test-views 10 --res 256 --spp 64 --test-spp 256)
        recipe=()
        case "$effect" in
        ao | aa) steps=64000 ;;
        gi) steps=60000 recipe=(--u0 8 --levels 6 --lr 0.0003) ;;
        dof) steps=26000 ;;
        multi) steps=20000 ;;
        ibl) steps=12000 ;;
        *) steps=32000 ;;
        esac
        train=(--steps "$steps" --batch-size 8 --val-every 2000 --val-batches 64 "${recipe[@]}")
        ;;
    paper)  # Sec. 4.1: 10 x 1,000 views, the effect's resolution and spp; 100 k iterations (Sec. 6)
        render=(--views 1000 --test-views 250)
        train=(--steps 100000 --batch-size 8)
        ;;
    *)
        echo "reproduce: unknown profile '$profile'; expected quick, cpu or paper" >&2
        exit 2
        ;;
    esac

    # The network is chosen on val (best.pt), scored once on the test scenes and once on a held-out
    # set of them rebuilt from other seeds, which nothing was tuned on.
    "$dsgen" render --effect "$effect" "${render[@]}" --out "$data"
    "$dsgen" render --effect "$effect" "${render[@]}" --scenes test --holdout --out "$holdout"
    # TRAIN_ARGS: more train options, e.g. TRAIN_ARGS="--threads 2" for a resume on a quiet machine.
    read -r -a extra <<< "${TRAIN_ARGS:-}"
    "$dsgen" train "$data" --out "$run" "${train[@]}" "${extra[@]}" --resume
    "$dsgen" evaluate "$run" "$data" --split test --baseline all --same-time --device auto
    "$dsgen" evaluate "$run" "$holdout" --split test --baseline all --same-time --device auto
    "$dsgen" report "$run"
}

main "$@"; exit

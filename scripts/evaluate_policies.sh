#!/usr/bin/env bash
# Re-runs every evaluation quoted in the shipped model cards (then scripts/write_model_cards.sh OUT rewrites them).
# Usage: scripts/evaluate_policies.sh [OUT]   (default runs/policy_eval; about 10 minutes on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-runs/policy_eval}
bin=.venv/bin

si=policies/single_integrator
$bin/gpg-eval --policy $si --scenario scenarios/n100/*.json --out $out/si_n100 --max-time 60
$bin/gpg-eval --policy $si --scenario scenarios/n100/*.json --out $out/si_n100_no_shield --max-time 60 --no-shield
$bin/gpg-eval --policy $si --scenario scenarios/n100_shuffled/*.json --out $out/si_n100_shuffled --max-time 60
$bin/gpg-eval --policy $si --scenario scenarios/n300/*.json --out $out/si_n300 --max-time 90
$bin/gpg-eval --policy $si --scenario scenarios/n1000/*.json --out $out/si_n1000 --max-time 60
$bin/gpg-eval --policy $si --scenario scenarios/dense_n100/*.json --out $out/si_dense_n100 --max-time 60
$bin/gpg-eval --policy $si --scenario scenarios/n110x100/*.json --out $out/si_n110x100 --max-time 60

sid=policies/single_integrator_delayed
$bin/gpg-eval --policy $sid --scenario scenarios/n100/*.json --out $out/sid_n100 --max-time 60
$bin/gpg-eval --policy $sid --scenario scenarios/dense_n100/*.json --out $out/sid_dense_n100 --max-time 60

di=policies/double_integrator
$bin/gpg-eval --policy $di --scenario scenarios/n100/*.json --out $out/di_n100 --max-time 60
$bin/gpg-eval --policy $di --scenario scenarios/dense_n100/*.json --out $out/di_dense_n100 --max-time 60

ob=policies/single_integrator_obstacles
$bin/gpg-eval --policy $ob --scenario scenarios/n100_obstacles/*.json --out $out/obstacles_n100 --max-time 60

vpg=policies/single_integrator/baselines/vpg_fc
$bin/gpg-eval --policy $vpg --scenario scenarios/n100/*.json --out $out/vpg_n100 --max-time 60

# GPG, VPG and the hand-written controller on every suite of each policy (the cards' ablation tables)
$bin/python scripts/ablation.py | tee $out/ablation.md

#!/usr/bin/env bash
# Rewrites every shipped MODEL_CARD.md from the evaluations of scripts/evaluate_policies.sh
# and each policy's CARD_NOTES.md.
# Usage: scripts/write_model_cards.sh [EVAL_DIR]   (default runs/policy_eval, as evaluate_policies.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-runs/policy_eval}
card=.venv/bin/gpg-card
# the policy's table from evaluate_policies.sh's ablation.md, under a heading of its own
ablation() { printf '\n\n## What the filter buys (scripts/ablation.py)\n'; awk -v name="### $1" '$0 == name {on = 1; next} /^### / {on = 0} on' $out/ablation.md; }
si=policies/single_integrator
$card $si --eval $out/si_n100 --eval $out/si_n100_no_shield --eval $out/si_n100_shuffled --eval $out/si_n300 --eval $out/si_n1000 --eval $out/si_dense_n100 --eval $out/si_n110x100 --eval $out/vpg_n100 \
  --compare "GPG (this policy)=$si/training_log.csv" \
  --compare "GPG, unclaimed goals (previous version)=$si/baselines/gpg_unclaimed_training_log.csv" \
  --compare "GPG K = 3 (first version)=$si/baselines/gpg_taps3_training_log.csv" \
  --compare "VPG (fully connected, assigned goals)=$si/baselines/vpg_fc_training_log.csv" \
  --compare "plain REINFORCE (paper, assigned goals, no shield)=$si/baselines/paper_reinforce_training_log.csv" \
  --notes "$(cat $si/CARD_NOTES.md; ablation single_integrator)"
sid=policies/single_integrator_delayed
$card $sid --eval $out/sid_n100 --eval $out/sid_dense_n100 \
  --compare "GPG, exact exchange (single_integrator)=$si/training_log.csv" \
  --notes "$(cat $sid/CARD_NOTES.md; ablation single_integrator_delayed)"
$card policies/double_integrator --eval $out/di_n100 --eval $out/di_dense_n100 \
  --notes "$(cat policies/double_integrator/CARD_NOTES.md; ablation double_integrator)"
$card policies/single_integrator_obstacles --eval $out/obstacles_n100 \
  --notes "$(cat policies/single_integrator_obstacles/CARD_NOTES.md; ablation single_integrator_obstacles)"

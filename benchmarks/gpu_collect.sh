#!/usr/bin/env bash
# Brings a gpu_session.sh run back through $OUT (at most 8 files of 16 MiB): logs, JSON and cards in one
# tar, each trained model's fp16 weights and card as a file of its own. Safe to call at any time.
set -u
J=${J:-/tmp/job}; R=${R:-runs}; OUT=${OUT:-out}; mkdir -p "$OUT"
tar czf "$OUT/results.tar.gz" --ignore-failed-read --exclude=paper_report.tar.gz -C / $(cd / && ls -d tmp/jobs/*.log "${J#/}"/*.log "${J#/}"/*.done \
  "${J#/}"/speed "${J#/}"/out "${J#/}"/paper_out 2>/dev/null) 2>/dev/null
# the training campaign's models (train_campaign.sh packs them as $J/seg_model.tar.gz, $J/raft_model.tar.gz)
cp "$J"/*_model.tar.gz "$OUT/" 2>/dev/null
cp "$J"/paper_out/paper_report.tar.gz "$OUT/" 2>/dev/null  # gpu_session.sh PAPER=1
for m in seg_model raft_small mono_small; do  # perception_gpu.sh's folders
  [ -d "$R/$m" ] && tar czf "$OUT/$m.tar.gz" --exclude='train_state.pt' -C "$R" "$m"
done
ls -la "$OUT"

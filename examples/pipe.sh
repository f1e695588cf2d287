#!/usr/bin/env bash
# The CLI pipes: every file argument accepts "-" for stdin/stdout.
set -euo pipefail
out=${1:-out/pipe}
droneshield simulate --scenario passive-only --seed 4 --out "$out"
droneshield validate "$out/site.json" "$out/detections.jsonl" "$out/truth.jsonl"
droneshield track --site "$out/site.json" --detections - --out - < "$out/detections.jsonl" \
  | tee "$out/tracks.jsonl" \
  | droneshield evaluate --truth "$out/truth.jsonl" --tracks - --site "$out/site.json"

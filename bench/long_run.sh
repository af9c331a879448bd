#!/usr/bin/env bash
# Long run (issue 8): train a dataset for MINUTES with the viewer open under Xvfb, orbiting the
# camera now and then, and check that training never produces a NaN, never stalls and that
# resident memory stops growing after the first minute (median of the last five minutes against
# minutes 1-3; evaluation peaks are in both).
#   bench/long_run.sh BUILD_DIR [DATA] [MINUTES] [OUT_DIR]
# Defaults: ../shared/data/lego_half, 30 minutes, runs/long_run. Writes OUT_DIR/report_MMM.json
# (the viewer's `report` each minute), OUT_DIR/rss.csv (seconds, VmRSS in MB every 10 s) and
# OUT_DIR/summary.txt; exits 1 when a check fails.
set -euo pipefail
build=${1:?usage: bench/long_run.sh BUILD_DIR [DATA] [MINUTES] [OUT_DIR]}
data=${2:-$(cd "$(dirname "$0")/.." && pwd)/../shared/data/lego_half}
minutes=${3:-30}
out=${4:-runs/long_run}
pleno=$build/pleno
[[ -x $pleno ]] || { echo "long_run: $pleno: not built" >&2; exit 2; }
[[ -e $data || $data == builtin:* ]] || { echo "long_run: $data: no such dataset" >&2; exit 2; }
mkdir -p "$out"
out=$(cd "$out" && pwd)
rm -f "$out"/report_*.json "$out"/rss.csv "$out"/summary.txt

# The script: train, then each minute a short orbit (renders at the dynamic resolution) and a report.
script=$out/long_run.script
{
  echo "watchdog $(( minutes * 60 + 600 ))"
  echo "train on"
  # Test PSNR on 2 views every 30 s of training: the first evaluation (and the first
  # full-resolution renders) fall in the first minute, so the memory baseline includes them.
  echo "set eval 30 2"
  echo "wait_steps 1 600"
  echo "report $out/report_000.json"
  for ((m = 1; m <= minutes; ++m)); do
    echo "drag 600 400 800 410 left 20"
    echo "wait_seconds 55"
    printf 'report %s/report_%03d.json\n' "$out" "$m"
  done
  echo "save_snapshot $out/snapshot.pleno"
  echo "wait_seconds 5"
  echo "quit"
} > "$script"

xvfb-run -a -s "-screen 0 1280x800x24" "$pleno" view "$data" --script "$script" --width 1280 --height 800 \
  > "$out/viewer.log" 2>&1 &
runner=$!
# Find the pleno process (xvfb-run forks it; its shell's command line also names pleno, so anchor).
pid=""
for _ in $(seq 1 100); do
  pid=$(pgrep -n -f "^$pleno view $data --script $script" || true)
  [[ -n $pid ]] && break
  sleep 0.2
done
[[ -n $pid ]] || { echo "long_run: the viewer did not start (see $out/viewer.log)" >&2; exit 1; }
start=$(date +%s)
echo "seconds,rss_mb" > "$out/rss.csv"
while kill -0 "$pid" 2>/dev/null; do
  rss=$(awk '/^VmRSS:/ {print $2}' "/proc/$pid/status" 2>/dev/null || true)
  [[ -n $rss ]] && echo "$(( $(date +%s) - start )),$(( rss / 1024 ))" >> "$out/rss.csv"
  sleep 10
done
rc=0
wait "$runner" || rc=$?

python3 - "$out" "$minutes" "$rc" <<'PY'
import csv, glob, json, math, sys
out, minutes, rc = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
reports = []
for f in sorted(glob.glob(out + "/report_*.json")):
    with open(f) as fh:
        text = fh.read().replace("nan", "NaN")
    reports.append(json.loads(text))
rss = [(int(r["seconds"]), int(r["rss_mb"])) for r in csv.DictReader(open(out + "/rss.csv"))]
fails, lines = [], []
if rc != 0: fails.append(f"viewer exit status {rc}")
if len(reports) != minutes + 1: fails.append(f"{len(reports)} reports, expected {minutes + 1}")
nan = [r for r in reports if not all(math.isfinite(r[k]) for k in ("loss", "train_psnr", "test_psnr"))]
if nan: fails.append(f"non-finite loss or PSNR in {len(nan)} reports")
skipped = reports[-1]["skipped_steps"] if reports else 0
if skipped: fails.append(f"{skipped} steps skipped for non-finite values")
stalls = [i for i in range(1, len(reports)) if reports[i]["step"] <= reports[i - 1]["step"]]
if stalls: fails.append(f"no training progress in minute(s) {stalls}")
errors = [r for r in reports if r["error"]]
if errors: fails.append("the session reported an error (see viewer.log)")
# Growth = a leak's signature: the median RSS of the last five minutes (before the final save)
# against the median of minutes 1-3. Evaluations and renders make transient peaks in both
# windows; the peak is reported separately.
def median(v):
    v = sorted(v)
    return v[len(v) // 2] if v else float("nan")
end = rss[-1][0] if rss else 0
after = [m for s, m in rss if s >= 60]
first = [m for s, m in rss if 60 <= s < 180] or after[:1]
last = [m for s, m in rss if max(180, end - 300) <= s <= end - 15] or after[-1:]
growth = (median(last) - median(first)) / median(first) * 100 if first and last else float("nan")
if not (growth < 5): fails.append(f"resident memory grew {growth:.1f}% after the first minute")
lines.append(f"minutes {minutes}, steps {reports[-1]['step'] if reports else 0}, skipped {skipped}")
for r in reports[:: max(1, len(reports) // 6)] + reports[-1:]:
    lines.append(f"  train {r['train_seconds']:7.1f} s  step {r['step']:6d}  loss {r['loss']:.5f}  "
                 f"train PSNR {r['train_psnr']:.2f}  test PSNR {r['test_psnr']:.2f}  "
                 f"UI frame median {r['ui_frame_ms_median']:.1f} ms p99 {r['ui_frame_ms_p99']:.1f} ms")
if after:
    lines.append(f"RSS median minutes 1-3 {median(first)} MB, last 5 minutes {median(last)} MB (growth {growth:.2f}%), "
                 f"peak {max(after)} MB")
lines.append("result: " + ("PASS" if not fails else "FAIL: " + "; ".join(fails)))
open(out + "/summary.txt", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
sys.exit(1 if fails else 0)
PY

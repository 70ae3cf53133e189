#!/usr/bin/env bash
# `make test` N times in a row while two CPU-bound processes run beside it (issue 24: the suite must hold on
# a loaded machine). Writes OUT/run-K.log (the whole output), OUT/load.log (the load average every 30 s) and
# OUT/summary.md (each run's exit status, duration and pytest's summary line). Run it under the shared lock:
#   flock /tmp/etamp-heavy.lock bash bench/make_test_under_load.sh 3 bench/results/2026-12-22/under-load
set -u
runs=${1:-3}
out=${2:-bench/results/under-load}
mkdir -p "$out"
hogs=()
for _ in 1 2; do
  python3 -c 'while 1: pass' &
  hogs+=($!)
done
(while sleep 30; do echo "$(date -u +%H:%M:%S) $(cut -d' ' -f1-3 /proc/loadavg)"; done) >"$out/load.log" &
sampler=$!
stop() {
  kill "${hogs[@]}" "$sampler" 2>/dev/null
  wait "${hogs[@]}" "$sampler" 2>/dev/null
}
trap stop EXIT
trap "exit 130" INT TERM  # the EXIT trap then stops the hogs; never go on to the next run
{
  echo "# make test, $runs runs in a row beside two CPU-bound processes"
  echo
  echo "Command: \`flock /tmp/etamp-heavy.lock bash bench/make_test_under_load.sh $runs $out\`"
  echo "(two \`python3 -c 'while 1: pass'\` run for the whole time, then are killed; $(nproc) CPUs;"
  echo "commit $(git rev-parse --short HEAD); the load average every 30 s is in load.log)"
  echo
  echo "| run | exit | minutes | load at start (1/5/15 min) | pytest |"
  echo "|---:|---:|---:|---|---|"
} >"$out/summary.md"
failed=0
for k in $(seq 1 "$runs"); do
  load=$(cut -d' ' -f1-3 /proc/loadavg)
  start=$(date +%s)
  timeout 5400 make test >"$out/run-$k.log" 2>&1
  code=$?
  minutes=$(( ($(date +%s) - start + 30) / 60 ))
  line=$(grep -E '^=*.*( passed| failed| error).* in [0-9.]+s' "$out/run-$k.log" | tail -1 | sed 's/=//g; s/^ *//; s/ *$//')
  echo "| $k | $code | $minutes | $load | ${line:-no pytest summary (see run-$k.log)} |" >>"$out/summary.md"
  [ "$code" -eq 0 ] || failed=1
done
exit $failed

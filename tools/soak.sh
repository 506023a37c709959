#!/usr/bin/env bash
# Soak test: dgvd with the shipped model at 20 Hz for N minutes on simulated inputs (a 100 Hz
# joint-state generator, 10 Hz priors with 4 objects, one started task), sampling dgvd's RSS
# every 10 s together with the machine's load (1-min load average, CPU busy % over the last
# 10 s) and dgvd's deadline-miss count, so misses can be matched with overload. Prints RSS after
# the first minute, at the end and the largest, the misses in 10-s windows with the CPU under
# and over 90 % busy, and dgvd's own exit report (cycles, misses, skipped periods, rt pool).
#
#   bash tools/soak.sh [minutes=60] [out_dir=results/soak]     (SKIP_BUILD=1: use target/release as it is)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
minutes=${1:-60}
out=${2:-results/soak}
mkdir -p "$out"
[ -n "${SKIP_BUILD:-}" ] || cargo build --release --quiet -p dgvd -p dgv-tools
ns="soak$$"
config="$out/dgvd.toml"
printf '[daemon]\nnamespace = "%s"\nrate_hz = 20.0\n[model]\npath = "%s"\n' "$ns" "$root/configs/models/dgv_lift.safetensors" > "$config"
DGV_CONFIG_DIR="$root/configs" target/release/dgvd --config "$config" 2> "$out/dgvd.log" &
dgvd=$!
pids=()
cleanup() { kill "${pids[@]}" 2>/dev/null || true; kill -TERM $dgvd 2>/dev/null || true; }
trap cleanup EXIT
sleep 0.5
target/release/dgv -n "$ns" pub joint_state --generate --rate 100 > /dev/null 2>&1 & pids+=($!)
target/release/dgv -n "$ns" pub perception_priors --generate --rate 10 --objects 4 > /dev/null 2>&1 & pids+=($!)
target/release/dgv -n "$ns" pub task_command --command start --arms both --instruction "lift the pot" > /dev/null 2>&1
echo "t_s,rss_kb,load1,cpu_busy_pct,misses_total,steal_pct" > "$out/rss.csv"
end=$(( $(date +%s) + minutes * 60 ))
t0=$(date +%s)
# busy (user nice system irq softirq), total without steal, and steal: the time the hypervisor
# ran something else while this VM wanted the CPU.
cpu() { awk '/^cpu / {print $2+$3+$4+$7+$8, $2+$3+$4+$5+$6+$7+$8, $9}' /proc/stat; }
read -r busy0 total0 steal0 < <(cpu)
while [ "$(date +%s)" -lt "$end" ]; do
  sleep 10
  read -r busy1 total1 steal1 < <(cpu)
  pct=$(( total1 > total0 ? 100 * (busy1 - busy0) / (total1 - total0) : 0 ))
  steal=$(( total1 > total0 ? 100 * (steal1 - steal0) / (total1 - total0 + steal1 - steal0) : 0 ))
  busy0=$busy1 total0=$total1 steal0=$steal1
  misses=$(target/release/dgv -n "$ns" echo diagnostics --count 1 --timeout-s 2 2>/dev/null \
    | grep -o 'misses=[0-9]*' | head -n 1 | cut -d= -f2)
  echo "$(( $(date +%s) - t0 )),$(awk '/VmRSS/ {print $2}' /proc/$dgvd/status),$(cut -d' ' -f1 /proc/loadavg),$pct,${misses:-},$steal" >> "$out/rss.csv"
done
kill "${pids[@]}" 2>/dev/null || true
kill -TERM $dgvd
wait $dgvd
trap - EXIT
awk -F, 'NR>1 && $1>=60 && !f {first=$2; f=1} NR>1 {last=$2; if ($2>max) max=$2} END {printf "RSS after 1 min %d kB, at the end %d kB, largest %d kB (growth %d kB)\n", first, last, max, last-first}' "$out/rss.csv" | tee "$out/summary.txt"
awk -F, 'NR>2 && $5!="" && p!="" {d=$5-p; if ($4>=90) {hot+=d; nh++} else {cool+=d; nc++}} NR>1 {p=$5}
  END {printf "deadline misses: %d in %d windows with the CPU >= 90 %% busy, %d in %d windows below\n", hot, nh, cool, nc}' \
  "$out/rss.csv" | tee -a "$out/summary.txt"
tail -n 1 "$out/dgvd.log" | tee -a "$out/summary.txt"

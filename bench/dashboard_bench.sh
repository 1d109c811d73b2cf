#!/usr/bin/env bash
# The dashboard's cost, on skyprobed running the simulator (not a test: figures, no pass/fail).
#   1. First load: the bytes a browser fetches for GET / before any image (the page, its CSS and
#      script, and the JSON the script asks for at once).
#   2. Polling tabs against the capture loop: the schedule lateness (skyprobe_schedule_lateness_seconds,
#      probe start minus its slot) over PHASE_S seconds with no client, then over PHASE_S seconds with
#      TABS pollers doing what an open page does (status every 5 s; on each new probe, the probe, its
#      view, the day's list and sky strip, the preview), in one run of one daemon.
# usage: bench/dashboard_bench.sh [--build DIR] [--tabs N] [--phase-s S]
set -euo pipefail
build=build tabs=20 phase_s=120
while [ $# -gt 0 ]; do
  case $1 in
    --build) build=$2; shift 2 ;;
    --tabs) tabs=$2; shift 2 ;;
    --phase-s) phase_s=$2; shift 2 ;;
    *) echo "usage: $0 [--build DIR] [--tabs N] [--phase-s S]" >&2; exit 2 ;;
  esac
done
work=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT

cat > "$work/config.json" <<JSON
{"site": {"latitude_deg": 47.37, "longitude_deg": 8.54, "time_zone": "Europe/Zurich"},
 "camera": {"simulator": {"width_px": 1200, "height_px": 800, "timing": "modern"}},
 "schedule": {"interval_s": 10},
 "storage": {"data_dir": "$work/data", "min_free_bytes": 1},
 "http": {"listen": "127.0.0.1:0"}}
JSON
"$build/bin/skyprobed" --config "$work/config.json" 2> "$work/log" &
pids+=($!)
port=
for _ in $(seq 100); do
  port=$(grep -o 'event=http_listening url=http://127.0.0.1:[0-9]*' "$work/log" | grep -o '[0-9]*$' || true)
  [ -n "$port" ] && break
  sleep 0.1
done
[ -n "$port" ] || { echo "skyprobed did not start" >&2; cat "$work/log" >&2; exit 1; }
base=http://127.0.0.1:$port
for _ in $(seq 600); do
  curl -sf "$base/api/v1/probes/latest" > /dev/null && break
  sleep 0.2
done

# 1. First load.
latest=$(curl -sf "$base/api/v1/probes/latest" | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
date=$(curl -sf "$base/api/v1/status" | python3 -c 'import json,sys; d=json.load(sys.stdin); print(d["last_probe"]["capture_start"][:10])')
total=0
for path in / /ui/app.css /ui/app.js /api/v1/status "/api/v1/probes/$latest" "/api/v1/probes/$latest/view" \
    "/api/v1/days/$date?format=series"; do
  n=$(curl -sf -o /dev/null -w '%{size_download}' "$base$path")
  printf '  %-40s %8d bytes\n' "$path" "$n"
  total=$((total + n))
done
echo "first load before images: $total bytes ($((total / 1024)) KiB; the budget is 300 KB)"
# What the day's probes add to it: the series' bytes per probe (a full day at one probe a minute is
# about 1000 probes; bench/micro/products_bench measures such a day's series directly).
count=$(curl -sf "$base/api/v1/days/$date?format=series" | python3 -c 'import json,sys; print(json.load(sys.stdin)["count"])')
empty=$(curl -sf -o /dev/null -w '%{size_download}' "$base/api/v1/days/1970-01-01?format=series")
series=$(curl -sf -o /dev/null -w '%{size_download}' "$base/api/v1/days/$date?format=series")
python3 -c "import sys; n,e,s=map(int,sys.argv[1:]); print(f'day series: {n} probes, {(s-e)/max(n,1):.0f} bytes per probe')" "$count" "$empty" "$series"

# 2. Lateness with and without pollers.
lateness() {  # prints "sum count" of the lateness summary
  curl -sf "$base/metrics" | awk '/^skyprobe_schedule_lateness_seconds_sum/ {s=$2} /^skyprobe_schedule_lateness_seconds_count/ {c=$2} END {print s, c}'
}
phase() {  # phase NAME: lateness over phase_s
  read -r s0 c0 < <(lateness)
  sleep "$phase_s"
  read -r s1 c1 < <(lateness)
  python3 -c "import sys; s0,c0,s1,c1=map(float,sys.argv[2:]); n=c1-c0; print(f'{sys.argv[1]}: {int(n)} probes, mean lateness {(s1-s0)/n*1e3:.1f} ms' if n else sys.argv[1]+': no probes')" "$1" "$s0" "$c0" "$s1" "$c1"
}
tab() {  # one open page
  local last=
  while true; do
    status=$(curl -sf "$base/api/v1/status") || true
    id=$(printf '%s' "$status" | python3 -c 'import json,sys; d=json.load(sys.stdin); print(d["last_probe"]["id"] if d.get("last_probe") else "")' 2>/dev/null || true)
    if [ -n "$id" ] && [ "$id" != "$last" ]; then
      last=$id
      for path in "/api/v1/probes/$id" "/api/v1/probes/$id/view" "/api/v1/probes/$id.jpg" \
          "/api/v1/days/$date?format=series" "/api/v1/days/$date/sky-strip.jpg"; do
        curl -sf -o /dev/null "$base$path" || true
      done
    fi
    sleep 5
  done
}
quiet=$(phase "no tabs")
for _ in $(seq "$tabs"); do tab & pids+=($!); done
busy=$(phase "$tabs tabs")
echo "$quiet"
echo "$busy"

#!/usr/bin/env bash
# Side by side with existing tools: the same simulated raw frames merged by skyprobe, by pfstools'
# pfshdrcalibrate and by HDRMerge (Debian packages), each scored against the simulator's truth with
# the bench's own metrics (`skyprobe bench --score`), one Markdown table of time and error.
#
#   bench/peers.sh [--build DIR] [--merge-build DIR] [--out DIR] [--size WxH] [--scenes "a b ..."] [--strategy NAME]
#                  [--threads N] [--cpus LIST] [--repeat R]
#                  [--tools "skyprobe skyprobe-full pfshdrcalibrate hdrmerge"]
#
# --build's skyprobe simulates the frames and scores every output; --merge-build's (default the same)
# runs `skyprobe merge`: a merge change is then compared before/after on the same frames and scorer.
#
# Relative-unit outputs (pfshdrcalibrate, HDRMerge) get one global scale fit and the lens's f/4
# vignetting divided out (a user would flat-field); skyprobe's probe is scored as written (cd/m²),
# with its validity channel (pixels without a valid sample are counted, not scored).
#
# Footprint: everything is scored on the production probe's half-size grid. The probe (and HDRMerge's
# DNG, developed by the production demosaic) has one 2x2 CFA quad per pixel. pfshdrcalibrate's image
# is demosaiced at full size by dcraw_emu (AHD), and the scorer box-averages each 2x2 of it onto the
# grid: a scored pixel then also mixes samples interpolated from the neighbouring quads, a low-pass
# that lowers the noise on a smooth sky (overcast, 1 frame, 1200x800: 0.738% sky RMS, against 0.943%
# with dcraw_emu's own half-size output), so a noise-bound row compares demosaics, not merges.
# `skyprobe-full` gives ours the same footprint: `skyprobe merge --demosaic full`, its RGB scored
# exactly as pfshdrcalibrate's is (box-averaged, no validity channel, no scale fit), timed like the rest.
#
# Times: wall and CPU (user + sys) seconds of each tool from the DNGs on disk to its output file,
# the median of R runs. Every tool, and the baseline, runs pinned to the same N CPUs with
# OMP_NUM_THREADS=N (CPUs 0..N-1, or --cpus LIST, a taskset list of N CPUs), so no tool gets more
# cores than another. The baseline, measured in the same
# run on the same CPUs, is sha256sum over the scene's DNGs; the "cpu x base" column divides each
# tool's CPU time by it, which stays comparable when other work loads the machine; "cpu x HDRMerge"
# divides it by HDRMerge's on the same scene.
# skyprobe is timed twice: as the whole `skyprobe merge` process (decode, merge, develop, write:
# what the peers' times cover) and as its merge stage alone (cpu_ms.merge from its JSON: the
# stage's elapsed time inside the process, so it includes any wait for the CPU under load).
# "start cpu s" is the CPU time of the tool's `--help` (process start: loading and relocating its
# shared libraries), measured the same way; pfshdrcalibrate is a pipeline of processes and has none.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build="$here/build"
merge_build=""
out="$here/out/peers"
size="5616x3744"
scenes="clear_high_sun clear_low_sun hazy scattered_sun_out sun_behind_cloud overcast twilight fast_clouds sun_too_bright"
strategy="paper"
threads=1
cpus=""
repeat=3
tools="skyprobe skyprobe-full pfshdrcalibrate hdrmerge"
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build=$2; shift 2 ;;
    --merge-build) merge_build=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --size) size=$2; shift 2 ;;
    --scenes) scenes=$2; shift 2 ;;
    --strategy) strategy=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --cpus) cpus=$2; shift 2 ;;
    --repeat) repeat=$2; shift 2 ;;
    --tools) tools=$2; shift 2 ;;
    *) echo "peers.sh: unknown option $1 (see the header of $0)" >&2; exit 2 ;;
  esac
done
case "$threads" in '' | *[!0-9]* | 0) echo "peers.sh: --threads must be a positive integer" >&2; exit 2 ;; esac
for t in $tools; do
  case "$t" in skyprobe | skyprobe-full | pfshdrcalibrate | hdrmerge) ;;
    *) echo "peers.sh: unknown tool $t" >&2; exit 2 ;;
  esac
done
case "$repeat" in '' | *[!0-9]* | 0) echo "peers.sh: --repeat must be a positive integer" >&2; exit 2 ;; esac
[ "$threads" -le "$(nproc)" ] || { echo "peers.sh: --threads $threads exceeds the $(nproc) CPUs here" >&2; exit 2; }
# The script pins itself: every tool it starts inherits the same CPUs.
taskset -cp "${cpus:-0-$((threads - 1))}" $$ >/dev/null
export OMP_NUM_THREADS=$threads
skyprobe="$build/bin/skyprobe"
merger="${merge_build:-$build}/bin/skyprobe"
for b in "$skyprobe" "$merger"; do
  [ -x "$b" ] || { echo "peers.sh: $b not built (cmake --build $(dirname "$(dirname "$b")") --target skyprobe)" >&2; exit 2; }
done

# The peers come from Debian: pfstools (pfshdrcalibrate), libraw-bin (dcraw_emu, which pfstools'
# own raw reader calls), hdrmerge; openimageio-tools (oiiotool) strips the full-size probe's validity.
missing=()
for p in pfstools libraw-bin hdrmerge python3 openimageio-tools; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "peers.sh: installing ${missing[*]}" >&2
  sudo_=""; [ "$(id -u)" -eq 0 ] || sudo_=sudo
  $sudo_ apt-get update -qq
  $sudo_ env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# timed LOG CMD...: runs CMD $repeat times; writes the median "wall cpu" seconds
# to LOG (cpu = user + sys) and keeps the last run's output in LOG.out.
timed() {
  local log=$1; shift
  local TIMEFORMAT='%R %U %S'
  : >"$log.runs"
  for _ in $(seq "$repeat"); do
    { time "$@" >"$log.out" 2>&1; } 2>"$log.time" ||
      { echo "peers.sh: failed: $*" >&2; cat "$log.out" >&2; return 1; }
    awk '{ printf "%s %.3f\n", $1, $2 + $3 }' "$log.time" >>"$log.runs"
  done
  python3 - "$log.runs" >"$log" <<'PY'
import statistics, sys
runs = [tuple(map(float, l.split())) for l in open(sys.argv[1]) if l.strip()]
print(f"{statistics.median(r[0] for r in runs):.3f} {statistics.median(r[1] for r in runs):.3f}")
PY
}

baseline() {  # DIR: the same-run CPU yardstick, over the same bytes every tool reads
  sha256sum "$1"/frames/*.dng >/dev/null
}

pfs_merge() {  # DIR: dcraw_emu (what pfsindcraw runs) to 16-bit linear PPM, then pfshdrcalibrate
  local dir=$1
  for f in "$dir"/frames/*.dng; do dcraw_emu -o 1 -4 -w "$f"; done
  python3 - "$dir" >"$dir/stack.hdrgen" <<'PY'
import json, sys
d = sys.argv[1]
for f in json.load(open(d + "/scene.json"))["frames"]:
    print(f"{d}/{f['file']}.ppm {1.0 / f['shutter_s']:.9g} {f['f_number']:g} {f['iso']} 0")
PY
  pfsinhdrgen "$dir/stack.hdrgen" | pfshdrcalibrate -r linear --bpp 16 | pfsout "$dir/pfshdrcalibrate.exr"
}

hdrmerge_merge() {  # DIR
  QT_QPA_PLATFORM=offscreen XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp} \
    hdrmerge -o "$1/hdrmerge.dng" -b 32 --no-align --no-crop -p none "$1"/frames/*.dng
}

ours_start() { "$merger" merge --help; }
hdrmerge_start() { QT_QPA_PLATFORM=offscreen XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp} hdrmerge --help; }

# The scene's site as `skyprobe merge` options: with it the merge knows where the sun is (its sun
# region keeps the disc from the shortest frame, as the daemon's merge does); without it the sun's
# motion during the bracket is treated like a cloud's.
site_options() {  # DIR (read once per scene, before any timing)
  python3 -c "import json,sys; s=json.load(open(sys.argv[1]))['site']; print('--lat', s['latitude_deg'], '--lon', s['longitude_deg'], '--elevation', s['elevation_m'])" "$1/scene.json"
}

ours_merge() {  # DIR (stdout: skyprobe's JSON, with cpu_ms per stage)
  # shellcheck disable=SC2086 # $site is several words
  "$merger" merge "$1"/frames/*.dng --calibration "$1/calibration.json" --out "$1/skyprobe.exr" $site
}

ours_full_merge() {  # DIR: the full-size probe (scored like the peers' full-size images)
  # shellcheck disable=SC2086
  "$merger" merge "$1"/frames/*.dng --calibration "$1/calibration.json" --out "$1/skyprobe-full.exr" --demosaic full $site
}

merge_stage_s() {  # DIR: the merge stage's elapsed seconds from the last `skyprobe merge` run's JSON
  python3 - "$1/skyprobe.seconds.out" <<'PY'
import json, sys
line = [l for l in open(sys.argv[1]) if l.startswith("{")][-1]
print(f"{json.loads(line)['cpu_ms']['merge'] / 1000.0:.3f}")
PY
}

score() {  # DIR TOOL FILE [extra score options]
  local dir=$1 tool=$2 file=$3; shift 3
  local wall cpu base_wall base_cpu stage=None start=None start_wall
  read -r wall cpu <"$dir/$tool.seconds"
  read -r base_wall base_cpu <"$dir/baseline.seconds"
  [ "$tool" != skyprobe ] || stage=$(merge_stage_s "$dir")
  [ ! -f "$dir/$tool.start.seconds" ] || read -r start_wall start <"$dir/$tool.start.seconds"
  if [ ! -f "$file" ]; then
    # HDRMerge exits 0 and writes nothing when given a single frame: a row that says so, not a crash.
    echo "peers.sh: $tool wrote no $file" >&2
    python3 -c "import json; print(json.dumps(dict(scene='$(basename "$dir")', strategy='$tool', failed='exited 0 without writing its output', wall_s=$wall, cpu_s=$cpu, baseline_cpu_s=$base_cpu)))" >>"$out/peers.jsonl"
    return 0
  fi
  "$skyprobe" bench --score "$file" --truth "$dir/truth.exr" --calibration "$dir/calibration.json" \
    --scene-json "$dir/scene.json" --tool "$tool" --seconds "$wall" "$@" |
    python3 -c "import json,sys; r=json.loads(sys.stdin.read()); r.update(wall_s=$wall, cpu_s=$cpu, baseline_wall_s=$base_wall, baseline_cpu_s=$base_cpu, merge_stage_s=$stage, start_cpu_s=$start); print(json.dumps(r))" \
      >>"$out/peers.jsonl"
}

mkdir -p "$out"
: >"$out/peers.jsonl"
load_start=$(cut -d' ' -f1-3 /proc/loadavg)
for scene in $scenes; do
  dir="$out/$scene"
  rm -rf "$dir"
  "$skyprobe" bench --frames-out "$dir" --scene "$scene" --strategy "$strategy" --size "$size" >/dev/null
  site=$(site_options "$dir")
  timed "$dir/baseline.seconds" baseline "$dir"
  for tool in $tools; do
    case "$tool" in
      skyprobe)
        timed "$dir/skyprobe.start.seconds" ours_start
        timed "$dir/skyprobe.seconds" ours_merge "$dir"
        score "$dir" skyprobe "$dir/skyprobe.exr" ;;
      skyprobe-full)
        timed "$dir/skyprobe-full.seconds" ours_full_merge "$dir"
        # Its RGB alone, so that the scorer treats it as it treats the peers' images (not timed).
        oiiotool "$dir/skyprobe-full.exr" --ch R,G,B -o "$dir/skyprobe-full-rgb.exr"
        score "$dir" skyprobe-full "$dir/skyprobe-full-rgb.exr" ;;
      pfshdrcalibrate)
        timed "$dir/pfshdrcalibrate.seconds" pfs_merge "$dir"
        score "$dir" pfshdrcalibrate "$dir/pfshdrcalibrate.exr" --fit-scale --flat-field-f-number 4 ;;
      hdrmerge)
        timed "$dir/hdrmerge.start.seconds" hdrmerge_start
        timed "$dir/hdrmerge.seconds" hdrmerge_merge "$dir"
        score "$dir" hdrmerge "$dir/hdrmerge.dng" --fit-scale --flat-field-f-number 4 ;;
    esac
  done
  rm -f "$dir"/frames/*.ppm
  echo "peers.sh: $scene done" >&2
done
load_end=$(cut -d' ' -f1-3 /proc/loadavg)

python3 - "$out/peers.jsonl" "$size" "$strategy" "$threads" "$repeat" "$load_start" "$load_end" >"$out/peers.md" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
size, strategy, threads, repeat, load_start, load_end = sys.argv[2:8]
print(f"Frames {size}, taken by the `{strategy}` strategy; each tool merges the same DNGs from disk, "
      f"pinned to {threads} CPU(s) with OMP_NUM_THREADS={threads}, median of {repeat} runs. "
      f"Load average (1, 5, 15 min) at the start: {load_start}; at the end: {load_end}.\n")
print("| scene | tool | frames | wall s | cpu s | cpu x base | cpu x HDRMerge | start cpu s | merge stage s "
      "| scale fit | sky rel RMS % | sky rel p99 % | sun energy err % | GHI err % | no-sample % "
      "| sun sampling err % | GHI sampling err % |")
print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
pct = lambda v: "n/a" if v is None else f"{100 * v:.3f}"
ratio = lambda a, b: f"{a / b:.1f}" if b else "n/a"
# The claim "faster than each peer": CPU against HDRMerge's on the same scene in the same run
# (n/a where HDRMerge did not run or wrote nothing).
hdrmerge_cpu = {r["scene"]: r["cpu_s"] for r in rows if r["strategy"] == "hdrmerge" and "failed" not in r}
for r in rows:
    if "failed" in r:
        print(f"| {r['scene']} | {r['strategy']} | | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | | | | | | "
              f"no output: {r['failed']} | | | | | | |")
        continue
    stage, start = r.get("merge_stage_s"), r.get("start_cpu_s")
    hdrmerge_s = hdrmerge_cpu.get(r["scene"])
    vs_hdrmerge = "n/a" if hdrmerge_s is None else f"{r['cpu_s'] / hdrmerge_s:.2f}"
    print(f"| {r['scene']} | {r['strategy']} | {r['frames']} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | "
          f"{ratio(r['cpu_s'], r['baseline_cpu_s'])} | {vs_hdrmerge} | "
          f"{'' if start is None else f'{start:.2f}'} | "
          f"{'' if stage is None else f'{stage:.2f}'} | "
          f"{r['scale_applied']:.4g} | {pct(r['sky_rel_rms'])} | {pct(r['sky_rel_p99'])} | "
          f"{pct(r['sun_energy_err'])} | {pct(r['ghi_err'])} | {100 * r.get('no_sample_fraction', 0):.4f} | "
          f"{pct(r.get('sun_sampling_err'))} | {pct(r.get('ghi_sampling_err'))} |")
print()
print("Baseline (sha256sum of the same DNGs on the same CPUs), cpu s: " +
      ", ".join(f"{r['scene']} {r['baseline_cpu_s']:.3f}" for r in rows if r['strategy'] == rows[0]['strategy']) +
      ".")
PY
cat "$out/peers.md"

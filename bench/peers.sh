#!/usr/bin/env bash
# Side by side with existing tools: the same simulated raw frames merged by skyprobe, by pfstools'
# pfshdrcalibrate and by HDRMerge (Debian packages), each scored against the simulator's truth with
# the bench's own metrics (`skyprobe bench --score`), one Markdown table of time and error.
#
#   bench/peers.sh [--build DIR] [--out DIR] [--size WxH] [--scenes "a b ..."] [--strategy NAME]
#
# Relative-unit outputs (pfshdrcalibrate, HDRMerge) get one global scale fit and the lens's f/4
# vignetting divided out (a user would flat-field); skyprobe's probe is scored as written (cd/m²).
# Times: wall and CPU (user + sys) seconds of each tool from the DNGs on disk to its output file.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build="$here/build"
out="$here/out/peers"
size="5616x3744"
scenes="clear_high_sun clear_low_sun overcast twilight sun_behind_cloud"
strategy="paper"
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --size) size=$2; shift 2 ;;
    --scenes) scenes=$2; shift 2 ;;
    --strategy) strategy=$2; shift 2 ;;
    *) echo "peers.sh: unknown option $1 (see the header of $0)" >&2; exit 2 ;;
  esac
done
skyprobe="$build/daemon/skyprobe"
[ -x "$skyprobe" ] || { echo "peers.sh: $skyprobe not built (cmake --build $build --target skyprobe)" >&2; exit 2; }

# The peers come from Debian: pfstools (pfshdrcalibrate), libraw-bin (dcraw_emu, which pfstools'
# own raw reader calls), hdrmerge.
missing=()
for p in pfstools libraw-bin hdrmerge python3; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "peers.sh: installing ${missing[*]}" >&2
  sudo_=""; [ "$(id -u)" -eq 0 ] || sudo_=sudo
  $sudo_ apt-get update -qq
  $sudo_ env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# timed LOG CMD...: runs CMD, appends "wall cpu" seconds to LOG.
timed() {
  local log=$1; shift
  local TIMEFORMAT='%R %U %S'
  { time "$@" >"$log.out" 2>&1; } 2>"$log.time" || { echo "peers.sh: failed: $*" >&2; cat "$log.out" >&2; return 1; }
  awk '{ printf "%s %.3f\n", $1, $2 + $3 }' "$log.time" >"$log"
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

ours_merge() {  # DIR
  "$skyprobe" merge "$1"/frames/*.dng --calibration "$1/calibration.json" --out "$1/skyprobe.exr"
}

score() {  # DIR TOOL FILE [extra score options]
  local dir=$1 tool=$2 file=$3; shift 3
  read -r wall cpu <"$dir/$tool.seconds"
  "$skyprobe" bench --score "$file" --truth "$dir/truth.exr" --calibration "$dir/calibration.json" \
    --scene-json "$dir/scene.json" --tool "$tool" --seconds "$wall" "$@" |
    python3 -c "import json,sys; r=json.loads(sys.stdin.read()); r['wall_s']=$wall; r['cpu_s']=$cpu; print(json.dumps(r))" \
    >>"$out/peers.jsonl"
}

mkdir -p "$out"
: >"$out/peers.jsonl"
for scene in $scenes; do
  dir="$out/$scene"
  rm -rf "$dir"
  "$skyprobe" bench --frames-out "$dir" --scene "$scene" --strategy "$strategy" --size "$size" >/dev/null
  timed "$dir/skyprobe.seconds" ours_merge "$dir"
  score "$dir" skyprobe "$dir/skyprobe.exr"
  timed "$dir/pfshdrcalibrate.seconds" pfs_merge "$dir"
  score "$dir" pfshdrcalibrate "$dir/pfshdrcalibrate.exr" --fit-scale --flat-field-f-number 4
  timed "$dir/hdrmerge.seconds" hdrmerge_merge "$dir"
  score "$dir" hdrmerge "$dir/hdrmerge.dng" --fit-scale --flat-field-f-number 4
  rm -f "$dir"/frames/*.ppm
  echo "peers.sh: $scene done" >&2
done

python3 - "$out/peers.jsonl" "$size" "$strategy" >"$out/peers.md" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
print(f"Frames {sys.argv[2]}, taken by the `{sys.argv[3]}` strategy; each tool merges the same DNGs from disk.\n")
print("| scene | tool | frames | wall s | cpu s | scale fit | sky rel RMS % | sky rel p99 % | sun energy err % | GHI err % |")
print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
pct = lambda v: "n/a" if v is None else f"{100 * v:.3f}"
for r in rows:
    print(f"| {r['scene']} | {r['strategy']} | {r['frames']} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | "
          f"{r['scale_applied']:.4g} | {pct(r['sky_rel_rms'])} | {pct(r['sky_rel_p99'])} | "
          f"{pct(r['sun_energy_err'])} | {pct(r['ghi_err'])} |")
PY
cat "$out/peers.md"

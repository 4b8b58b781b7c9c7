#!/usr/bin/env bash
# The real-time factors that `thorgrasp bench --json` reports, measured the same way (the summary's
# real_time_factor of `run`) for any build, so that a build from before `bench --json` can be
# compared side by side with one after it on the same machine:
#   tools/real_time_factors.sh THORGRASP_BINARY [SCENE]
# prints one line per figure: with video, without, with video on one core (taskset -c 0), two
# episodes at once without video, and a 4-episode `stress --jobs 2` campaign's episodes per minute.
set -euo pipefail
binary=$(realpath "$1")
scene=${2:-scenes/pringles_push.json}
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
rtf() { python3 -c "import json,sys; print(round(json.load(open(sys.argv[1]))['real_time_factor'], 3))" "$1"; }

"$binary" run "$scene" --quiet --video "$tmp/v.mp4" --summary "$tmp/video.json" > /dev/null
echo "video           $(rtf "$tmp/video.json")"
"$binary" run "$scene" --quiet --summary "$tmp/no_video.json" > /dev/null
echo "no_video        $(rtf "$tmp/no_video.json")"
taskset -c 0 "$binary" run "$scene" --quiet --video "$tmp/v1.mp4" --summary "$tmp/one_core.json" > /dev/null
echo "video_one_core  $(rtf "$tmp/one_core.json")"
"$binary" run "$scene" --quiet --summary "$tmp/a.json" > /dev/null &
"$binary" run "$scene" --quiet --summary "$tmp/b.json" > /dev/null
wait
echo "two_workers     $(rtf "$tmp/a.json") $(rtf "$tmp/b.json")"
"$binary" stress "$scene" --episodes 4 --jobs 2 --quiet --out "$tmp/stress" > /dev/null
python3 -c "import json,sys; s=json.load(open(sys.argv[1])); print('episodes_per_minute', round(60*s['episodes']/s['wall_s'], 2))" "$tmp/stress/summary.json"

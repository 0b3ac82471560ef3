#!/usr/bin/env bash
# The viewer screenshots of README.md and docs/recordings.md, made from the bundled scenarios:
#
#   docs/make_screenshots.sh   # writes docs/viewer_double_slit.png, viewer_arm_reach.png, viewer_cylinder_push.png,
#                              # viewer_panda_push.png (after python3 robots/tools/fetch_example_robot_data.py)
#
# Records an episode of each with the release binary (at its last step: the recording's
# blueprint follows the latest step), opens each recording in the Rerun
# viewer (rerun-sdk 0.36.3, the SDK's version; PATHINT_RERUN_CLI names another `rerun`) under
# a virtual X display with software Vulkan (Debian: xvfb, xdotool, mesa-vulkan-drivers), and saves what
# it shows. The viewer exits with an error once the picture is saved; the PNG is what counts.
set -euo pipefail
cd "$(dirname "$0")/.."
rerun=${PATHINT_RERUN_CLI:-target/rerun-venv/bin/rerun}
if [ ! -x "$rerun" ]; then
  python3 -m venv target/rerun-venv
  target/rerun-venv/bin/pip install --quiet --disable-pip-version-check rerun-sdk==0.36.3
fi
for tool in xvfb-run xdotool; do
  command -v $tool >/dev/null || { echo "needs $tool (apt-get install xvfb xdotool mesa-vulkan-drivers)" >&2; exit 1; }
done
cargo build --release --quiet
out=target/screenshots
mkdir -p "$out"
# The slit as the README's main job records it (the first of 20 episodes that gets through);
# the arm's and the pushing tasks' first episodes.
declare -A extra=(
  [double_slit]="--episodes 20 --record-episode first-survivor"
  [arm_reach]=""
  [cylinder_push]=""
  [panda_push]=""
)
for scenario in double_slit arm_reach cylinder_push panda_push; do
  # shellcheck disable=SC2086
  target/release/pathint run "scenarios/$scenario.toml" --quiet ${extra[$scenario]} --record "$out/$scenario.rrd" >/dev/null
  shot=$out/$scenario.png
  png=docs/viewer_$scenario.png
  rm -f "$shot"
  # A fresh viewer state: one persisted by an earlier session can restore another window.
  rm -rf "$out/state" && mkdir -p "$out/state"
  # The viewer in the background and the pointer moved to the screen's corner while it starts,
  # so that no hover tooltip covers the view.
  XDG_DATA_HOME="$out/state" timeout 180 xvfb-run -a -s "-screen 0 1600x900x24" bash -c '
    "$1" "$2" --renderer vulkan --window-size 1600x900 --screenshot-to "$3" & pid=$!
    for _ in 1 2 3 4 5 6 7 8 9 10; do sleep 0.5; xdotool mousemove 0 0 2>/dev/null; done
    wait $pid' _ "$rerun" "$out/$scenario.rrd" "$shot" >"$out/$scenario.log" 2>&1 || true
  [ -s "$shot" ] || { echo "no screenshot of $scenario; the viewer said:" >&2; tail "$out/$scenario.log" >&2; exit 1; }
  # The viewer renders at twice the window size: the docs' copy is halved.
  python3 docs/halve_png.py "$shot" "$png"
  echo "wrote $png"
done

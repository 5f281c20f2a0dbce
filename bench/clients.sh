#!/usr/bin/env bash
# Do our layered files open right in the applications users have?
#
#     bash bench/clients.sh [PHOTO]        (default: scikit-image's coffee, with two objects)
#
# Renders the photo with --layers to .ora, .psd and .tif at 8 and 16 bits, flattens each
# file in Krita (`krita FILE --export`) and in GIMP (batch: load, flatten, save), and prints
# the 99.9th-percentile difference of each flattened result from the drawing PNG of the same
# render, in 8-bit levels, colour-managed (an embedded profile is converted to sRGB, as a
# viewer would). Target: every pair within 2 levels. A modal dialog makes an application
# hang: each run has a timeout, and a timeout is a failure. GIMP 2.10 has no OpenRaster
# reader on Debian: that pair is reported as not readable, not as a failure.
#
# Installs Krita, GIMP and Xvfb from the distribution when they are missing (root, apt-get).
# Environment: PYTHON (default python3), TIMEOUT seconds per application run (default 180),
# KEEP=1 keeps the working folder.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
PYTHON="${PYTHON:-python3}"
TIMEOUT="${TIMEOUT:-180}"
export PYTHONPATH="$ROOT${PYTHONPATH:+:$PYTHONPATH}"

missing=()
command -v krita >/dev/null || missing+=(krita)
command -v gimp-console >/dev/null || missing+=(gimp)
command -v Xvfb >/dev/null || missing+=(xvfb)
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing ${missing[*]} from the distribution" >&2
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
fi

WORK="$(mktemp -d /tmp/pencilstudio-clients.XXXXXX)"
XVFB_PID=
cleanup() {
  [ -n "$XVFB_PID" ] && kill "$XVFB_PID" 2>/dev/null || true
  [ "${KEEP:-0}" = 1 ] && echo "kept $WORK" >&2 || rm -rf "$WORK"
}
trap cleanup EXIT

# Krita needs an X display (its offscreen platform does not export); find a free one.
display=95
while [ -e "/tmp/.X11-unix/X$display" ] || [ -e "/tmp/.X$display-lock" ]; do
  display=$((display + 1))
done
Xvfb ":$display" -screen 0 1280x1024x24 -nolisten tcp >/dev/null 2>&1 &
XVFB_PID=$!
export DISPLAY=":$display"

# The photo, and an object label image so the files hold object layers too.
PHOTO="${1:-}"
LABELS=()
if [ -z "$PHOTO" ]; then
  PHOTO="$WORK/coffee.png"
  "$PYTHON" - "$PHOTO" "$WORK/objects.png" <<'EOF'
import sys

import cv2
import numpy as np
from skimage import data

photo = data.coffee()
cv2.imwrite(sys.argv[1], photo[..., ::-1])
labels = np.zeros(photo.shape[:2], np.uint8)
labels[40:330, 90:470] = 1  # the saucer
labels[60:250, 160:420] = 2  # the cup, nearer
cv2.imwrite(sys.argv[2], labels)
EOF
  LABELS=(--objects "$WORK/objects.png")
fi

for bits in 8 16; do
  for ext in ora psd tif; do
    "$PYTHON" -m pencilstudio render "$PHOTO" "${LABELS[@]}" -q --bit-depth "$bits" \
      -o "$WORK/drawing-$bits.png" --layers "$WORK/layers-$bits.$ext"
  done
done

# Each application run gets its own home, so no first-run state or old settings leak in.
fresh_home() {
  local home="$WORK/home-$1"
  rm -rf "$home" && mkdir -p "$home/config" "$home/run" && chmod 700 "$home/run"
  echo "$home"
}

krita_flatten() {  # IN OUT
  local home
  home="$(fresh_home krita)"
  HOME="$home" XDG_CONFIG_HOME="$home/config" XDG_RUNTIME_DIR="$home/run" \
    timeout "$TIMEOUT" krita --nosplash "$1" --export --export-filename "$2" \
    >"$2.log" 2>&1
}

gimp_flatten() {  # IN OUT
  local home
  home="$(fresh_home gimp)"
  HOME="$home" XDG_CONFIG_HOME="$home/config" XDG_RUNTIME_DIR="$home/run" \
    timeout "$TIMEOUT" gimp-console -i -n -d -f -b "
    (let* ((img (car (gimp-file-load RUN-NONINTERACTIVE \"$1\" \"$1\")))
           (layer (car (gimp-image-flatten img))))
      (gimp-file-save RUN-NONINTERACTIVE img layer \"$2\" \"$2\"))" -b '(gimp-quit 0)' \
    >"$2.log" 2>&1
}

for bits in 8 16; do
  for ext in ora psd tif; do
    for app in krita gimp; do
      out="$WORK/$app-$bits-$ext.png"
      set +e
      "${app}_flatten" "$WORK/layers-$bits.$ext" "$out"
      echo $? >"$out.rc"
      set -e
    done
  done
done

"$PYTHON" - "$WORK" "$TIMEOUT" <<'EOF'
import sys
from pathlib import Path

import numpy as np

from pencilstudio.errors import PencilError
from pencilstudio.io.images import load_image

work, timeout = Path(sys.argv[1]), sys.argv[2]
print("| file | Krita 99.9 % | Krita max | GIMP 99.9 % | GIMP max |")
print("|---|---|---|---|---|")
failed = 0
for bits in (8, 16):
    drawing = load_image(work / f"drawing-{bits}.png")
    for ext in ("ora", "psd", "tif"):
        cells = []
        for app in ("krita", "gimp"):
            out = work / f"{app}-{bits}-{ext}.png"
            rc = int((work / f"{app}-{bits}-{ext}.png.rc").read_text())
            if rc == 124:
                cells += [f"hung ({timeout} s: a dialog?)", "-"]
                failed += 1
                continue
            try:
                flat = load_image(out)
            except PencilError:
                if app == "gimp" and ext == "ora":
                    cells += ["not readable", "-"]
                else:
                    cells += [f"no output (exit {rc})", "-"]
                    failed += 1
                continue
            if flat.shape != drawing.shape:
                cells += [f"size {flat.shape[1]} x {flat.shape[0]}", "-"]
                failed += 1
                continue
            diff = np.abs(flat - drawing) * 255
            p999 = float(np.percentile(diff, 99.9))
            failed += p999 > 2
            cells += [f"{p999:.2f}", f"{diff.max():.1f}"]
        print(f"| .{ext} {bits}-bit | " + " | ".join(cells) + " |")
print(f"\n{failed} pair(s) off target (99.9th percentile within 2 levels of 255)")
sys.exit(1 if failed else 0)
EOF

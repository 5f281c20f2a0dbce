#!/usr/bin/env bash
# Build the one-folder Linux bundle dist/pencilstudio/ with PyInstaller, smoke-test it, and
# pack it as dist/pencilstudio-VERSION-linux-ARCH.tar.gz.
#   packaging/build.sh [--no-tarball]   (PYTHON=... chooses the interpreter; default python3)
# Steps: validate the .desktop entry and the AppStream metainfo, run PyInstaller on
# packaging/pencilstudio.spec, add install.sh and the share/ tree (menu entry, metainfo,
# icons), then run the bundle from an empty folder with a clean environment: --version,
# `render` of the sample photo, and the editor (the .desktop entry's Exec line, offscreen,
# with PENCILSTUDIO_QUIT_AFTER_LOAD=1 so it quits once the photo is shown).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT="$PWD"
TARBALL_TOO=1
case "${1:-}" in
  "") ;;
  --no-tarball) TARBALL_TOO=0 ;;  # CI: packing takes about a minute and proves nothing new
  *) echo "usage: packaging/build.sh [--no-tarball]" >&2; exit 2 ;;
esac
PY="${PYTHON:-python3}"
EDITOR_TIMEOUT="${EDITOR_TIMEOUT:-120}"  # seconds the editor may take to open the sample and quit
APP_ID=io.github.pencilstudio.PencilStudio
DESKTOP="packaging/$APP_ID.desktop"
METAINFO="packaging/$APP_ID.metainfo.xml"
SAMPLE="$ROOT/resources/sample.jpg"
DIST="$ROOT/dist"
BUNDLE="$DIST/pencilstudio"
VERSION="$("$PY" -c 'import tomllib; print(tomllib.load(open("pyproject.toml", "rb"))["project"]["version"])')"
TARBALL="$DIST/pencilstudio-$VERSION-linux-$(uname -m).tar.gz"

timings=()
t0=$(date +%s.%N)
lap() {  # lap NAME: record the seconds since the previous lap
  local t1
  t1=$(date +%s.%N)
  timings+=("$(awk -v a="$t0" -v b="$t1" -v n="$1" 'BEGIN { printf "%-28s %7.1f s", n, b - a }')")
  t0=$t1
}
say() { printf '\n== %s\n' "$*"; }
fail() {
  printf '%s\n' "${timings[@]}" >&2
  echo "build.sh: $*" >&2
  exit 1
}

say "validating the desktop entry and the AppStream metainfo"
if ! command -v desktop-file-validate >/dev/null || ! command -v appstreamcli >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    say "installing the system packages desktop-file-utils and appstream with apt-get"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq desktop-file-utils appstream >/dev/null
  else
    fail "desktop-file-validate and appstreamcli are needed (Debian: apt-get install desktop-file-utils appstream)"
  fi
fi
desktop-file-validate "$DESKTOP"
appstreamcli validate --no-net "$METAINFO"
lap "validate"

say "PyInstaller"
if ! "$PY" -m PyInstaller --version >/dev/null 2>&1; then
  "$PY" -m pip install -q "pyinstaller>=6.10"
fi
"$PY" -m PyInstaller --version
rm -rf "$BUNDLE" "$TARBALL"
"$PY" -m PyInstaller --noconfirm --clean --log-level WARN \
  --distpath "$DIST" --workpath "$ROOT/build/pyinstaller" packaging/pencilstudio.spec
lap "pyinstaller"

say "adding install.sh and share/ (menu entry, metainfo, icons)"
install -m 755 packaging/install.sh "$BUNDLE/install.sh"
install -D -m 644 "$DESKTOP" "$BUNDLE/share/applications/$APP_ID.desktop"
install -D -m 644 "$METAINFO" "$BUNDLE/share/metainfo/$APP_ID.metainfo.xml"
install -D -m 644 resources/icons/pencilstudio.svg \
  "$BUNDLE/share/icons/hicolor/scalable/apps/$APP_ID.svg"
for png in resources/icons/pencilstudio-*.png; do
  size="${png##*-}"
  size="${size%.png}"
  install -D -m 644 "$png" "$BUNDLE/share/icons/hicolor/${size}x${size}/apps/$APP_ID.png"
done
cp LICENSE "$BUNDLE/LICENSE"

say "smoke test: the bundle, from an empty folder, with a clean environment"
SMOKE="$(mktemp -d)"
trap 'rm -rf "$SMOKE"' EXIT
run() {  # the bundle sees neither this checkout nor this shell's Python settings
  (cd "$SMOKE" && env -i PATH=/usr/bin:/bin HOME="$SMOKE" LANG=C.UTF-8 \
    QT_QPA_PLATFORM=offscreen "$@")
}
got="$(run "$BUNDLE/pencilstudio" --version)"
[ "$got" = "pencilstudio $VERSION" ] || fail "--version printed '$got', not 'pencilstudio $VERSION'"
echo "--version: $got"
lap "smoke: --version"

run "$BUNDLE/pencilstudio" render "$SAMPLE" -o "$SMOKE/out.png"
"$PY" packaging/check_drawing.py "$SAMPLE" "$SMOKE/out.png"
cp "$SMOKE/out.png" "$DIST/smoke-render.png"
lap "smoke: render sample"

# the editor, started the way the menu entry starts it
exec_line="$(sed -n 's/^Exec=//p' "$DESKTOP")"
read -r -a argv <<<"${exec_line//%f/$SAMPLE}"
argv[0]="$BUNDLE/${argv[0]}"
set +e
out="$(run PENCILSTUDIO_QUIT_AFTER_LOAD=1 timeout "$EDITOR_TIMEOUT" "${argv[@]}" 2>&1)"
rc=$?
set -e
echo "$out" | tail -n 5
[ "$rc" = 0 ] || fail "the editor exited with status $rc (124 = still running after $EDITOR_TIMEOUT s)"
# the editor says `loaded PATH WxH` once the photo's first preview is on screen
grep -q "^loaded .*sample\.jpg" <<<"$out" || fail "the editor quit without saying it loaded the sample"
lap "smoke: editor opens sample"

if [ "$TARBALL_TOO" = 1 ]; then
  say "packing"
  tar -C "$DIST" -czf "$TARBALL" pencilstudio
  lap "tar.gz"
fi

say "done"
printf '%s\n' "${timings[@]}"
echo "bundle:  $(du -sh "$BUNDLE" | cut -f1)  $BUNDLE ($(find "$BUNDLE" -type f | wc -l) files)"
if [ "$TARBALL_TOO" = 1 ]; then echo "tarball: $(du -sh "$TARBALL" | cut -f1)  $TARBALL"; fi

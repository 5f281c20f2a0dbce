#!/usr/bin/env bash
# Install the PencilStudio bundle for this user (or under PREFIX): a `pencilstudio` command,
# the menu entry, the AppStream metainfo and the icons. build.sh copies this script into
# dist/pencilstudio/; run it from there. `./install.sh --uninstall` removes what it installed.
set -euo pipefail

APP_ID=io.github.pencilstudio.PencilStudio
BUNDLE="$(cd "$(dirname "$0")" && pwd)"
PREFIX="${PREFIX:-$HOME/.local}"
SHARE="$PREFIX/share"

if [ ! -x "$BUNDLE/pencilstudio" ] || [ ! -d "$BUNDLE/share" ]; then
  echo "install.sh: run the copy inside the unpacked bundle (dist/pencilstudio/install.sh)" >&2
  exit 2
fi

icons=("$BUNDLE"/share/icons/hicolor/*/apps/"$APP_ID".*)
installed=("$PREFIX/bin/pencilstudio" "$SHARE/applications/$APP_ID.desktop"
           "$SHARE/metainfo/$APP_ID.metainfo.xml")
for icon in "${icons[@]}"; do installed+=("$SHARE/${icon#"$BUNDLE/share/"}"); done

refresh() {
  if command -v update-desktop-database >/dev/null; then
    update-desktop-database -q "$SHARE/applications" || true
  fi
  if command -v gtk-update-icon-cache >/dev/null; then
    gtk-update-icon-cache -q -t "$SHARE/icons/hicolor" || true
  fi
}

# After an uninstall: the caches refresh() wrote where nothing else is left to index, and
# the folders install made that are empty now (never share/ or bin/ themselves).
tidy() {
  if ! compgen -G "$SHARE/applications/*.desktop" >/dev/null; then
    rm -f "$SHARE/applications/mimeinfo.cache"
  fi
  if [ -d "$SHARE/icons/hicolor" ] &&
     [ -z "$(find "$SHARE/icons/hicolor" -type f ! -name icon-theme.cache -print -quit)" ]; then
    rm -f "$SHARE/icons/hicolor/icon-theme.cache"
  fi
  if [ -d "$SHARE/icons/hicolor" ]; then
    find "$SHARE/icons/hicolor" -depth -type d -empty -delete
  fi
  rmdir "$SHARE/icons" "$SHARE/applications" "$SHARE/metainfo" 2>/dev/null || true
}

if [ "${1:-}" = "--uninstall" ]; then
  rm -f "${installed[@]}"
  refresh
  tidy
  echo "removed PencilStudio's command, menu entry and icons from $PREFIX"
  exit 0
fi

mkdir -p "$PREFIX/bin" "$SHARE/applications" "$SHARE/metainfo"
ln -sfn "$BUNDLE/pencilstudio" "$PREFIX/bin/pencilstudio"
# the menu entry runs this bundle by its full path, whether or not PREFIX/bin is on PATH
sed -e "s|^Exec=pencilstudio|Exec=\"$BUNDLE/pencilstudio\"|" \
    -e "s|^TryExec=pencilstudio|TryExec=$BUNDLE/pencilstudio|" \
    "$BUNDLE/share/applications/$APP_ID.desktop" > "$SHARE/applications/$APP_ID.desktop"
cp "$BUNDLE/share/metainfo/$APP_ID.metainfo.xml" "$SHARE/metainfo/"
for icon in "${icons[@]}"; do install -D -m 644 "$icon" "$SHARE/${icon#"$BUNDLE/share/"}"; done
refresh
echo "installed: $PREFIX/bin/pencilstudio -> $BUNDLE/pencilstudio; menu entry and icons in $SHARE"
case ":$PATH:" in
  *":$PREFIX/bin:"*) ;;
  *) echo "note: $PREFIX/bin is not on your PATH (the menu entry works without it)" ;;
esac

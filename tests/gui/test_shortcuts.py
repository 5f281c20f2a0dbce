"""The README's table of keyboard shortcuts is the window's: every key a shortcut of
the window's actions has is in the table, in the row that names the action, and the
table lists no key the window lacks."""

from __future__ import annotations

import re
from pathlib import Path

from PySide6.QtGui import QAction, QKeySequence

README = Path(__file__).resolve().parents[2] / "README.md"
#: Quit is the platform's Quit key (QKeySequence.StandardKey.Quit): Ctrl+Q on Linux
#: desktops (X11 and Wayland), none on the offscreen platform the tests run on
QUIT_KEY = "Ctrl+Q"


def shortcut_rows() -> list[tuple[list[str], str]]:
    """(keys, description) per row of the README's shortcut table."""
    text = README.read_text(encoding="utf-8").split("### Keyboard shortcuts", 1)[1]
    rows = []
    for line in text.splitlines()[1:]:
        if line.startswith("#"):
            break
        if line.startswith("|") and not set(line) <= set("|-: "):
            keys, what = (cell.strip() for cell in line.strip("|").split("|"))
            rows.append((re.findall(r"`([^`]+)`", keys), what))
    assert rows[0] == ([], "what it does"), "the table's header moved"
    return rows[1:]


def typed(key: str) -> bool:
    """Whether a key sequence is one a user types: modifiers and one character
    (not the aliases a standard key adds, such as Alt+Backspace or the Undo key)."""
    last = "+" if key.endswith("++") else key.rsplit("+", 1)[-1]
    return len(last) == 1


def plain(text: str) -> str:
    return text.replace("&", "").replace("…", "")


def test_the_readme_shortcut_table_is_the_windows_actions(window):
    actions: dict[str, QAction] = {}
    for action in window.findChildren(QAction):
        for sequence in action.shortcuts():
            key = sequence.toString(QKeySequence.SequenceFormat.PortableText)
            if typed(key):
                assert key not in actions, f"{key} is the shortcut of two actions"
                actions[key] = action
    # Quit takes the platform's key, whatever it is (none here)
    quit_key = QKeySequence(QKeySequence.StandardKey.Quit)
    assert window.quit_action.shortcut() == quit_key
    if quit_key.isEmpty():
        actions[QUIT_KEY] = window.quit_action

    listed = {}
    for keys, what in shortcut_rows():
        assert keys, f"a row without keys: {what}"
        for key in keys:
            normal = QKeySequence(key).toString(QKeySequence.SequenceFormat.PortableText)
            assert normal == key, f"write {key!r} as {normal!r}"
            assert key not in listed, f"{key} is in two rows"
            listed[key] = what
    assert set(listed) == set(actions), (
        f"in the README only: {sorted(set(listed) - set(actions))}; "
        f"in the window only: {sorted(set(actions) - set(listed))}"
    )
    for key, action in actions.items():
        assert plain(action.text()).lower() in listed[key].lower(), (
            f"{key} is {plain(action.text())!r}, the README says {listed[key]!r}"
        )

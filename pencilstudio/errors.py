"""The one exception type a user sees (and the kind of it that says a size)."""


class PencilError(Exception):
    """A user's mistake or a bad file, with a one-line reason.

    The CLI prints ``str(error)`` to stderr and exits non-zero; the editor shows it
    in a message box. Never raise it for a programming error.
    """


class TooLarge(PencilError):
    """An image with more pixels than a limit: its ``width``, ``height`` and the
    ``limit``, so that each face can say whose limit it is and the way out."""

    def __init__(self, message: str, width: int, height: int, limit: int) -> None:
        super().__init__(message)
        self.width, self.height, self.limit = width, height, limit

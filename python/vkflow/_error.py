"""vkflow.Error: every failure of the library, with its ErrorCode (no import of the extension)."""


class Error(Exception):
    """A vkflow failure.

    ``code`` is the library's ErrorCode (``vkflow.ErrorCode``: ``code.name`` is the C++ name,
    e.g. ``"kInvalidArgument"``, ``int(code)`` its number); ``hint`` the ErrorHint (the remedy,
    ``kNone`` if none applies); ``str(error)`` the library's message.
    """

    def __init__(self, code, message, hint=None):
        super().__init__(message)
        self.code = code
        self.message = message
        self.hint = hint

    def __repr__(self):
        return f"vkflow.Error({self.code.name}, {self.message!r})"

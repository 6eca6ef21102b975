"""Exceptions raised for bad input, and the helper that keeps their messages short."""

#: Longest echo of a user's value in an error message [characters].
MAX_ECHO = 80
#: Longest error message [characters]; a longer one is cut (a safety net: every message
#: that echoes a value goes through :func:`short_repr`).
MAX_MESSAGE = 1000


def short_repr(value, limit: int = MAX_ECHO) -> str:
    """``repr(value)`` cut to about ``limit`` characters (a 200,000-element list must not
    become a 1 MB error line); a cut repr ends with ``... (N chars)``."""
    if isinstance(value, (list, tuple)) and len(value) > 8:
        # never build the full repr of a huge sequence just to cut it
        head = ", ".join(short_repr(v, limit // 4) for v in value[:4])
        text = f"[{head}, ... ({len(value)} entries)]"
        return text if len(text) <= limit + 30 else text[:limit] + "..."
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 256:
        # repr of an int over 4300 digits raises; the size is what matters here
        return f"<an integer of about {int(value.bit_length() * 0.30103) + 1} digits>"
    try:
        text = repr(value)
    except Exception:  # noqa: BLE001 - a broken __repr__ must not hide the real error
        text = f"<{type(value).__name__}>"
    if len(text) > limit:
        return f"{text[:limit]}... ({len(text)} chars)"
    return text


class InputError(ValueError):
    """Bad user input: a scenario key, a value, a flag or a file.

    The message is one line that names the field, the value and what is allowed.
    The CLI prints it and exits with code 2.
    """

    def __init__(self, message="", *args):
        message = str(message)
        if "\n" in message or "\r" in message:
            message = " ".join(message.split())
        if len(message) > MAX_MESSAGE:
            message = message[:MAX_MESSAGE] + "..."
        super().__init__(message, *args)

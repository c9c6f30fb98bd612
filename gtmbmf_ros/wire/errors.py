"""WireError: the single exception of the wire codec."""

CAUSES = ("type", "layout", "size", "too_large", "nonfinite", "integer", "range",
          "shape", "missing")


class WireError(ValueError):
    """A message does not match its schema.

    ``cause`` is a short stable string (one of ``CAUSES``) suitable as a drop
    counter key; ``detail`` is a human readable explanation.
    """

    def __init__(self, cause: str, detail: str = ""):
        self.cause = cause
        self.detail = detail
        super().__init__(f"{cause}: {detail}" if detail else cause)

"""WireError: the single exception of the wire codec; SchemaError: a bad msg_schemas file."""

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


class SchemaError(ValueError):
    """A msg_schemas file breaks the schema format (unknown key, wrong type, bad value).

    ``file`` is the file, ``key`` the dotted path of the offending key (e.g.
    ``segments[3].validation.finit``); the message names both.
    """

    def __init__(self, file: str, key: str, problem: str):
        self.file = file
        self.key = key
        self.problem = problem
        super().__init__(f"{file}: {key}: {problem}" if key else f"{file}: {problem}")

"""The one exception type a user sees.

Every check on user input raises :class:`TestbedError` with the offending field
named (``field``) and what is accepted in the message; the CLI prints the message
and exits with code 2, writing nothing.
"""

from __future__ import annotations


class TestbedError(Exception):
    """Bad input or an impossible request, reported to the user.

    Attributes:
        field: dotted name of the offending input (``"suspension.ks"``), or None.
    """

    __test__ = False  # not a pytest test class, despite the name

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.field = field

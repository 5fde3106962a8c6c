"""Exceptions raised by pfdea.

Every check on user input raises :class:`InputError` (a ``ValueError``) with a message that names
the offending file or argument and says what is wrong with it, so that a bad input never turns
into a silent NaN or a crash deep inside numpy.
"""


__all__ = ["PfdeaError", "InputError", "PfdeaWarning"]


class PfdeaError(Exception):
    """Base class of every error pfdea raises on purpose."""


class InputError(PfdeaError, ValueError):
    """An input (file, array, transform, parameter) is unusable; the message says which and why.

    Examples
    --------
    >>> from pfdea.errors import InputError
    >>> try:
    ...     raise InputError("femur.stl: file is empty")
    ... except ValueError as err:
    ...     print(err)
    femur.stl: file is empty
    """


class PfdeaWarning(UserWarning):
    """Base class of pfdea's warnings: a result that may be wrong. The same text is kept in the
    result object (a ``warnings``/``notes`` field) and in the provenance of tables saved from it,
    so it is never lost with the console output."""

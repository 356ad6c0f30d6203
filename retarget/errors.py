"""The error classes a user can cause. The CLI prints their message as one line and exits 1.

One family, rooted at :class:`RetargetError`:

- :class:`InputError`: an input file (or a value read from one) is missing, unreadable or unusable; the message
  starts with the file's name when it is known (``path: reason``). :class:`SkeletonError` is the kind raised
  where no file is known yet (the readers add the file's name).
- :class:`ConfigError`: a config value is wrong; the message names the file and the key path.
- :class:`SolverError`: the solver was given settings or goals it cannot work with (also a ``ValueError``).
- :class:`OutputError`: an output cannot be written (it would overwrite an input or another output, it exists,
  its folder is missing or read-only, the disk is full).

Anything else that escapes is a bug: the CLI reports it as an internal error (exit code 70).
"""

from __future__ import annotations


class RetargetError(Exception):
    """Base class: a problem with the user's input, reported as one line without a traceback."""


class InputError(RetargetError):
    """An input is missing, unreadable, or not what it claims to be: ``InputError(path, reason)`` reads
    ``path: reason``; ``InputError(reason)`` (no file known yet) reads ``reason``."""

    def __init__(self, path: object, reason: str | None = None) -> None:
        if reason is None:
            self.path, self.reason = None, str(path)
        else:
            self.path, self.reason = str(path), reason
        super().__init__(self.reason if self.path is None else f"{self.path}: {self.reason}")

    def in_file(self, path: object) -> InputError:
        """This error naming ``path`` (itself when it names a file already), of the same class."""
        if self.path is not None:
            return self
        err = InputError(path, self.reason)
        err.__class__ = type(self)
        return err


InputFileError = InputError
"""The former name of :class:`InputError`."""


class SkeletonError(InputError):
    """A skeleton is unusable: no joints, a broken hierarchy, a joint name that is not there."""


class ConfigError(RetargetError):
    """A config file names an unknown key or joint, or holds a value of the wrong type or range."""

    def __init__(self, path: object, key: str, reason: str) -> None:
        self.path = "" if path is None else str(path)
        self.key = key
        self.reason = reason
        where = f"{self.path}: " if self.path else ""
        super().__init__(f"{where}{key}: {reason}")


class SolverError(RetargetError, ValueError):
    """The solver cannot work with its settings, effectors or goals (wrong shape, range or count)."""


class ConstraintError(RetargetError, ValueError):
    """A joint limit that cannot be built: a range outside -180..180 degrees, inverted or empty, cones that do not
    make a region (a config reports it as a :class:`ConfigError` at its key path)."""


class OutputError(RetargetError):
    """An output cannot be written: it would overwrite an input or another output, it exists, or its folder is
    missing or not writable."""


class MappingError(RetargetError):
    """The automatic map is not a whole humanoid map (a required body part has no joint, or a skeleton is not a
    humanoid), and neither a config nor ``allow_partial`` says to go on."""

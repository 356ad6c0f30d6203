"""The error classes a user can cause. The CLI prints their message as one line and exits 1."""

from __future__ import annotations


class RetargetError(Exception):
    """Base class: a problem with the user's input, reported as one line without a traceback."""


class InputFileError(RetargetError):
    """A file is missing, unreadable, or not what it claims to be (``path: reason``)."""

    def __init__(self, path: object, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


class ConfigError(RetargetError):
    """A config file names an unknown key or joint, or holds a value of the wrong type or range."""

    def __init__(self, path: object, key: str, reason: str) -> None:
        self.path = str(path)
        self.key = key
        self.reason = reason
        where = f"{self.path}: " if self.path else ""
        super().__init__(f"{where}{key}: {reason}")


class SkeletonError(RetargetError):
    """A skeleton is unusable: no joints, a broken hierarchy, a joint name that is not there."""


class OutputError(RetargetError):
    """An output cannot be written: it would overwrite an input, or its folder is not writable."""


class MappingError(RetargetError):
    """The automatic map is not a whole humanoid map (a required body part has no joint, or a skeleton is not a
    humanoid), and neither a config nor ``allow_partial`` says to go on."""

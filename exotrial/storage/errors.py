"""The storage's one error type."""


class StorageError(RuntimeError):
    """A file that cannot be read or written, named with the problem and the fix."""

"""HDF5 recording: one file per trial written atomically, plus a session manifest."""

from .store import SessionStore, StorageError, open_session, read_trial

__all__ = ["SessionStore", "StorageError", "open_session", "read_trial"]

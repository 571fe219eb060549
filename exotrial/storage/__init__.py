"""HDF5 recording: one file per trial written atomically, plus a session manifest; and the one
reader of what was recorded."""

from .errors import StorageError
from .reader import (
    RecordedSession,
    RecordedTrial,
    SessionTrial,
    find_sessions,
    read_session,
    read_trial,
)
from .store import SessionStore, open_session

__all__ = ["RecordedSession", "RecordedTrial", "SessionStore", "SessionTrial", "StorageError",
           "find_sessions", "open_session", "read_session", "read_trial"]

"""exotrial: sprint-task experiments on a 1-DOF knee exoskeleton with emulated inertia compensation.

The science follows Aguirre-Ollinger et al., "A 1-DOF assistive exoskeleton with inertia
compensation: effects on the agility of leg swing motion" (see ../shared/paper).
"""

__all__ = ["__version__", "read_session", "read_trial"]


def __getattr__(name: str):
    """``exotrial.read_trial`` and ``exotrial.read_session`` without importing h5py and pandas
    into every process that imports exotrial (the device worker does not need them)."""
    if name == "__version__":  # pyproject.toml's, as installed (exotrial/provenance.py)
        from .provenance import version

        return version()
    if name in ("read_trial", "read_session"):
        from .storage import reader

        return getattr(reader, name)
    raise AttributeError(f"module 'exotrial' has no attribute {name!r}")

"""What the forkserver that starts worker processes loads once, before any worker forks from it:
the worker's modules and the compiled loop (:func:`exotrial.kernel.warm`). A worker then starts
in ~0.1 s instead of the ~1 s a fresh interpreter needs (numpy, numba, loading the kernels):
what a study of a hundred simulated subjects, or a test suite, starts a hundred times."""

from ..kernel import warm
from . import worker  # noqa: F401 (loaded here so that no worker imports it again)

warm()

"""What the forkserver that starts worker processes (:mod:`exotrial.device.start`) loads once,
before any worker forks from it: the worker's modules and the compiled loop
(:func:`exotrial.device.fast_trial.warm`). A worker then starts in ~0.02 s instead of the
~1 s a fresh interpreter needs (numpy, numba, loading the kernels): what a study of a hundred
simulated subjects, or a test suite, starts a hundred times.

The session side's modules too: multiprocessing imports the main script again in each child
(``exotrial-run``'s ``exotrial.cli.run``, a user's session script), and those import these (h5py
and pydantic's models among them, ~0.5 s a worker if every child imported them afresh). Not
``exotrial.cli.run`` itself: the child runs it as its main module, which must not be imported
already. Here, in the top layer, because it imports the session side."""

from ..device import worker  # noqa: F401 (loaded here so that no worker imports it again)
from ..device.fast_trial import warm
from ..session import setup  # noqa: F401 (and what a user's session script imports)

warm()

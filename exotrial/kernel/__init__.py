"""The per-tick mathematics compiled with numba: controller, plant, subject, task and safety.

Why numba: the loop is thousands of tiny scalar steps (a 15 s trial is 15 000 ticks of some
200 floating-point operations each), where CPython spends ~50x the arithmetic on interpretation
and numpy's per-call overhead is larger than the work. numba compiles the same Python source
to machine code, needs no compiler on the machine (``emd`` already depends on it, so it is no
new dependency), and keeps IEEE semantics without ``fastmath``, so the compiled step equals the
plain reference classes sample for sample (tests/test_kernel.py holds that). Cython or C would
need a build step in the install; JAX or PyTorch are built for arrays, not 1 kHz scalar loops.

State lives in flat float64 arrays with named indices (``controller.py``, ``world.py``,
``loop.py``); the plain classes (:class:`~exotrial.control.controller.Controller`,
:class:`~exotrial.sim.rig.SimRig`, :class:`~exotrial.device.trial.TrialLoop` ...) stay the
readable reference and the path for rigs the compiled loop does not cover (CAN, fault
injection, commissioning). :mod:`exotrial.device.fast_trial` moves a trial's state between
the two; this package imports nothing above :mod:`exotrial.sim` (the import contracts in
pyproject.toml say so).

Compiled code is cached on disk (:mod:`.jit`), in a folder keyed by a digest of this package's
source (numba itself only checks the stamp of the file a function is in, not of the functions
it calls), and :func:`exotrial.device.fast_trial.warm` loads it (~0.3 s; compiling it the
first time on a machine takes ~15-20 s on the 2-core VMs here) when a worker starts, so no
trial ever compiles.
"""


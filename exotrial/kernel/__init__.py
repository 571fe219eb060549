"""The trial's compiled tick and run of ticks, and why the per-tick mathematics is numba.

Why numba: the loop is thousands of tiny scalar steps (a 15 s trial is 15 000 ticks of some
200 floating-point operations each), where CPython spends ~50x the arithmetic on interpretation
and numpy's per-call overhead is larger than the work. numba compiles the same Python source
to machine code, needs no compiler on the machine (``emd`` already depends on it, so it is no
new dependency), and keeps IEEE semantics without ``fastmath``, so the compiled step equals the
interpreter's run of the same source sample for sample (tests/test_kernel.py holds that).
Cython or C would need a build step in the install; JAX or PyTorch are built for arrays, not
1 kHz scalar loops.

Each per-tick operation exists once, as a compiled function in the module that names it: the
controller (:mod:`exotrial.control.controller`, :mod:`exotrial.control.admittance`), the task
(:mod:`exotrial.taskmath`), the plant, rig and subject (:mod:`exotrial.sim.plant`,
:mod:`~exotrial.sim.rig`, :mod:`~exotrial.sim.subject`), the safety's checks (:mod:`.loop`).
Their state lives in float64 arrays whose layouts are declared once (:mod:`exotrial.jit.layout`);
the readable classes (:class:`~exotrial.control.controller.Controller`,
:class:`~exotrial.sim.rig.SimRig`, :class:`~exotrial.device.trial.TrialLoop` ...) are named
views over those arrays that call the same functions. :func:`.loop.control_tick` is the tick
every rig runs: the real rig from Python around its CAN I/O, the simulated rig inside the
compiled :func:`.loop.run`. Run with ``NUMBA_DISABLE_JIT=1``, the same source is interpreted:
the reference the tests compare the compiled code with.

Compiled code is cached on disk (:mod:`exotrial.jit.cache`), in a folder keyed by a digest of
the kernels' source (numba itself only checks the stamp of the file a function is in, not of
the functions it calls), and :func:`exotrial.device.fast_trial.warm` loads it (~0.3 s;
compiling it the first time on a machine takes ~15-20 s on the 2-core VMs here) when a worker
starts, so no trial ever compiles.
"""


"""The sampled channels: one row of a trial's data, in order, with units.

A leaf module shared by the compiled loop, the worker's ring, the session's HDF5 files and
the GUI, so that a column's index is declared once.
"""

#: (name, unit) of every sampled channel, in row order.
CHANNELS: tuple[tuple[str, str], ...] = (
    ("t", "s"), ("theta", "rad"), ("omega", "rad/s"), ("acc", "rad/s^2"), ("tau_s", "N m"),
    ("tau_cmd", "N m"), ("tau_ic", "N m"), ("I_c", "kg m^2"), ("Omega_h", "rad/s"),
    ("x_ref", "rad"), ("x_h", "rad"), ("e_x", "rad"), ("theta_ref", "rad"), ("safety", "flags"),
    ("period", "s"), ("tau_drive", "N m"),
)
CH = {name: i for i, (name, _) in enumerate(CHANNELS)}

"""exotrial: sprint-task experiments on a 1-DOF knee exoskeleton with emulated inertia compensation.

The science follows Aguirre-Ollinger et al., "A 1-DOF assistive exoskeleton with inertia
compensation: effects on the agility of leg swing motion" (see ../shared/paper).
"""

__version__ = "0.1.0"

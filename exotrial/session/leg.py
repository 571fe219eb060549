"""The subject's leg model a session records for the analysis's inverse dynamics
(:mod:`exotrial.analysis.work`): the protocol's ``analysis.leg``, else, on the simulated rig,
the simulated person's own leg, else Winter's table at the paper's subjects' mean build. The
manifest's ``leg_model`` holds the values and where they came from."""

from __future__ import annotations

from ..control.params import LegParams
from ..device.rigfile import RigFile
from ..protocol.models import Protocol
from ..sim import population

LEG_KEY = "leg_model"


def winter_leg(mass_kg: float, height_m: float) -> LegParams:
    """Shank and foot about the knee from Winter's table (Winter 2009, Table 4.1), with the
    passive damping and stiffness at the middle of the simulated population's ranges."""
    m, length = population.LEG_MASS_SHARE * mass_kg, population.LEG_LENGTH_SHARE * height_m
    return LegParams(I_h=m * (population.LEG_GYRATION_KNEE * length) ** 2,
                     k_grav=m * population.G * population.LEG_COM * length, b_h=0.26, k_h=0.55)


def leg_model(protocol: Protocol, rig: RigFile, seed: int, spread: float) -> dict:
    """The manifest's ``leg_model``: I_h, b_h, k_h, k_grav, the brace's brace_k (None:
    rigid) and brace_b, and ``source``."""
    given = protocol.analysis.leg
    simulated = rig.backend in ("sim", "can_sim")
    brace_k, brace_b = None, 0.0
    if given is not None:
        leg, source = LegParams(I_h=given.I_h_kgm2, b_h=given.b_h_Nms, k_h=given.k_h_Nm,
                                k_grav=given.k_grav_Nm), "protocol"
        brace_k, brace_b = given.brace_k_Nm, given.brace_b_Nms
    elif simulated:
        leg, source = population.draw(seed, spread).leg, "simulated subject"
    else:
        leg = winter_leg(population.MASS_KG, population.HEIGHT_M)
        source = (f"default: Winter's table at {population.MASS_KG} kg, "
                  f"{population.HEIGHT_M} m (no analysis.leg in the protocol)")
    if simulated and brace_k is None:  # the simulated brace's own (sim.truth)
        truth = rig.plant_truth()
        brace_k, brace_b = truth.k_b, truth.b_b
    return {"I_h": leg.I_h, "b_h": leg.b_h, "k_h": leg.k_h, "k_grav": leg.k_grav,
            "brace_k": brace_k, "brace_b": brace_b, "source": source}

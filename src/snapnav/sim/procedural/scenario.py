"""A procedural world and a variation as a :class:`~snapnav.sim.scenarios.Scenario`."""

from __future__ import annotations

from snapnav.sim.procedural.build import parse_name
from snapnav.sim.procedural.plans import plan
from snapnav.sim.procedural.variation import Variation
from snapnav.sim.scenarios import Scenario, ground_camera
from snapnav.sim.scenarios import half_resolution as half_resolution_camera

# --------------------------------------------------------------------------------------------------
# Scenarios
# --------------------------------------------------------------------------------------------------


def procedural_scenario(
    kind: str,
    seed: int,
    variation: Variation | None = None,
    half_resolution: bool = False,
    time_limit_factor: float = 3.0,
    route_m: float | None = None,
) -> Scenario:
    """A ground-robot :class:`~snapnav.sim.scenarios.Scenario` in world ``proc:kind:seed`` with
    ``variation`` (default: the nominal :class:`Variation`); ``half_resolution`` renders at
    320×240 instead of 640×480 (same field of view); ``route_m`` teaches only the first metres
    of the route (short tests)."""
    v = variation or Variation()
    p = plan(kind, seed)
    cam = ground_camera()
    if half_resolution:
        cam = half_resolution_camera(cam)
    return Scenario(
        name=p.name, world=p.name, robot="diff_drive", camera=cam, start=p.start,
        script=p.script(v.teach_speed_mps, route_m), camera_hz=v.camera_hz, slip_sigma=v.slip_sigma,
        motor_tau_s=v.motor_tau_s, latency_s=v.latency_s, time_limit_factor=time_limit_factor,
        description=p.description,
    )  # fmt: skip


def scenario_from_name(name: str) -> Scenario:
    """The scenario ``proc:KIND:SEED[:sampled|fixed|nominal]``: the world of (kind, seed) with
    :meth:`Variation.sample` (seed), :meth:`Variation.fixed` or the nominal variation."""
    kind, seed, var = parse_name(name)
    v = {"sampled": Variation.sample(seed), "fixed": Variation.fixed(), "nominal": Variation()}[var]
    return procedural_scenario(kind, seed, v)

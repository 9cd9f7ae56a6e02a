"""Simulated worlds as MuJoCo MJCF generated in Python, textured with real photographs.

A :class:`World` is plain data: the MJCF text, the texture assets (name → PNG bytes) and a few
facts the runner needs (extent, the surface the robot moves on). It imports no MuJoCo;
:func:`snapnav.sim.render.compile_world` turns it into a model.

Conventions: world frame W is x east, y north, z up (metres); the robot moves on z = 0 (the floor or
the water surface). Walls are textured planes, visible from the side given in
:meth:`SceneBuilder.wall`.
Every world has a mocap body ``camera_rig`` carrying the camera ``eye`` that the renderer moves.

Scenes (:data:`WORLDS`):

- ``office`` — a 7.6 m × 6.8 m room with photo-mosaic walls, a low-contrast floor, three textured
  objects and a plain, feature-poor stretch of wall ahead of the second leg of the taught U-shaped
  path (about 13 m).
- ``twin_walls`` — a large plain room with two identical, strongly textured free-standing walls
  (thesis 7.1.2, fig. 7.4–7.5) and one distinct poster seen only at the end of the path.
- ``harbor`` — a lake: water, a boathouse with textured (darker) walls, and far-shore buildings
  60–150 m away, far beyond the depth sensor's 4 m (thesis 7.2), under a sky.
- ``mini`` — a 4 m × 3 m room with three textured walls, for seconds-long closed-loop tests.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from snapnav.errors import InputError
from snapnav.sim import textures

RGB = NDArray[np.uint8]


@dataclass(frozen=True)
class World:
    """A scene ready to compile: MJCF text plus its texture assets (name → PNG bytes)."""

    name: str
    xml: str
    assets: Mapping[str, bytes] = field(repr=False)
    extent_m: float
    description: str = ""
    #: Floor plan for plots: wall segments ((x0, y0), (x1, y1)) and object footprints (polygons).
    walls: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = ()
    objects: tuple[tuple[tuple[float, float], ...], ...] = ()


def _f(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


class SceneBuilder:
    """Collects textures, materials and geoms, and writes them as one MJCF document.

    Only visual geoms are created (``contype = conaffinity = 0``): the simulator moves the robot
    with its own dynamics (``dynamics.py``) and MuJoCo only renders.
    """

    def __init__(self, name: str, extent_m: float, near_m: float = 0.02, far_m: float = 60.0):
        if not 0 < near_m < far_m:
            raise InputError(f"clipping planes must satisfy 0 < near < far, got {near_m}, {far_m}")
        self.name = name
        self.extent_m = float(extent_m)
        self.near_m = near_m
        self.far_m = far_m
        self._assets: dict[str, bytes] = {}
        self._asset_xml: list[str] = []
        self._body_xml: list[str] = []
        self._walls: list[tuple[tuple[float, float], tuple[float, float]]] = []
        self._objects: list[tuple[tuple[float, float], ...]] = []
        self._ambient = (0.35, 0.35, 0.35)
        self._headlight_diffuse = (0.45, 0.45, 0.45)
        self._n = 0

    # -- assets -----------------------------------------------------------------------------------
    def material(
        self,
        name: str,
        image: RGB | None = None,
        rgba: Sequence[float] = (1.0, 1.0, 1.0, 1.0),
        texrepeat: tuple[float, float] = (1.0, 1.0),
        texuniform: bool = False,
        emission: float = 0.0,
    ) -> str:
        """Declare a material (optionally textured with an RGB image); returns its name."""
        tex_attr = ""
        if image is not None:
            fname = f"{name}.png"
            self._assets[fname] = textures.png_bytes(image)
            self._asset_xml.append(f'<texture name="{name}" type="2d" file="{fname}"/>')
            tex_attr = (
                f' texture="{name}" texrepeat="{_f(*texrepeat)}"'
                f' texuniform="{"true" if texuniform else "false"}"'
            )
        self._asset_xml.append(
            f'<material name="{name}"{tex_attr} rgba="{_f(*rgba)}" specular="0" shininess="0"'
            f' reflectance="0" emission="{emission:.3g}"/>'
        )
        return name

    def sky(self, top: Sequence[float], horizon: Sequence[float]) -> None:
        """A gradient skybox (``top`` and ``horizon`` RGB in 0–1)."""
        self._asset_xml.append(
            f'<texture name="sky" type="skybox" builtin="gradient" rgb1="{_f(*top)}" '
            f'rgb2="{_f(*horizon)}" width="256" height="1536"/>'
        )

    def lighting(self, ambient: float, headlight: float, overhead: float = 0.0) -> None:
        """Lighting without shadows: ambient, a headlight at the camera and (``overhead`` > 0) a
        directional light from straight above, intensities 0–1. The overhead light lights floors
        and leaves all vertical walls alike (twin walls stay twins)."""
        self._ambient = (ambient,) * 3
        self._headlight_diffuse = (headlight,) * 3
        if overhead > 0:
            self._body_xml.append(
                f'<light name="overhead" directional="true" dir="0 0 -1" pos="0 0 10" '
                f'diffuse="{_f(overhead, overhead, overhead)}" specular="0 0 0" '
                'castshadow="false"/>'
            )

    # -- geometry ---------------------------------------------------------------------------------
    def _name(self, prefix: str) -> str:
        self._n += 1
        return f"{prefix}{self._n}"

    def wall(
        self,
        a: Sequence[float],
        b: Sequence[float],
        z0: float,
        z1: float,
        material: str,
        plot: bool = True,
    ) -> None:
        """A vertical textured rectangle from floor point ``a`` to ``b`` (x, y), heights z0..z1.

        Its texture reads left to right from ``a`` to ``b`` for a viewer on the right-hand side of
        the direction a → b (so the walls of a room listed clockwise, seen from above, face inward).
        ``plot`` False leaves it out of the floor plan used by plots.
        """
        ax, ay = float(a[0]), float(a[1])
        bx, by = float(b[0]), float(b[1])
        length = math.hypot(bx - ax, by - ay)
        if length <= 0 or z1 <= z0:
            raise InputError(f"degenerate wall {a} → {b}, z {z0}..{z1}")
        tx, ty = (bx - ax) / length, (by - ay) / length
        if plot:
            self._walls.append(((ax, ay), (bx, by)))
        cx, cy, cz = (ax + bx) / 2, (ay + by) / 2, (z0 + z1) / 2
        self._body_xml.append(
            f'<geom name="{self._name("wall")}" type="plane" pos="{_f(cx, cy, cz)}" '
            f'xyaxes="{_f(tx, ty, 0, 0, 0, 1)}" size="{_f(length / 2, (z1 - z0) / 2, 0.1)}" '
            f'material="{material}" contype="0" conaffinity="0"/>'
        )

    def poster(
        self, center: Sequence[float], facing: Sequence[float], width: float, height: float,
        material: str, z0: float = 0.2,
    ) -> None:  # fmt: skip
        """A free-standing panel at ``center`` (x, y) turned to face the point ``facing``."""
        nx, ny = float(facing[0]) - float(center[0]), float(facing[1]) - float(center[1])
        norm = math.hypot(nx, ny)
        if norm <= 0:
            raise InputError("a poster cannot face its own centre")
        tx, ty = -ny / norm, nx / norm  # the right-hand side of t is the facing direction
        a = (center[0] - tx * width / 2, center[1] - ty * width / 2)
        b = (center[0] + tx * width / 2, center[1] + ty * width / 2)
        self.wall(a, b, z0, z0 + height, material)

    def floor(self, material: str, center: Sequence[float], half_size: Sequence[float]) -> None:
        """A horizontal plane at z = 0 (x, y centre and half sizes), visible from above."""
        self._body_xml.append(
            f'<geom name="{self._name("floor")}" type="plane" pos="{_f(center[0], center[1], 0)}" '
            f'size="{_f(half_size[0], half_size[1], 0.1)}" material="{material}" '
            'contype="0" conaffinity="0"/>'
        )

    def ceiling(
        self, material: str, center: Sequence[float], half_size: Sequence[float], z: float
    ) -> None:
        """A horizontal plane at height ``z`` facing down."""
        self._body_xml.append(
            f'<geom name="{self._name("ceiling")}" type="plane" '
            f'pos="{_f(center[0], center[1], z)}" '
            f'xyaxes="1 0 0 0 -1 0" size="{_f(half_size[0], half_size[1], 0.1)}" '
            f'material="{material}" contype="0" conaffinity="0"/>'
        )

    def box(
        self,
        center: Sequence[float],
        half_size: Sequence[float],
        material: str,
        yaw_rad: float = 0.0,
    ) -> None:
        """A box (centre x, y, z; half sizes), rotated by ``yaw_rad`` about z."""
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        hx, hy = float(half_size[0]), float(half_size[1])
        self._objects.append(
            tuple(
                (float(center[0]) + c * px - s * py, float(center[1]) + s * px + c * py)
                for px, py in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))
            )
        )
        self._body_xml.append(
            f'<geom name="{self._name("box")}" type="box" pos="{_f(*center)}" '
            f'euler="0 0 {yaw_rad:.6g}" size="{_f(*half_size)}" material="{material}" '
            'contype="0" conaffinity="0"/>'
        )

    def cylinder(
        self, center: Sequence[float], radius: float, half_height: float, material: str
    ) -> None:
        """An upright cylinder."""
        self._objects.append(
            tuple(
                (center[0] + radius * math.cos(a), center[1] + radius * math.sin(a))
                for a in np.linspace(0, 2 * math.pi, 13)[:-1]
            )
        )
        self._body_xml.append(
            f'<geom name="{self._name("cyl")}" type="cylinder" pos="{_f(*center)}" '
            f'size="{_f(radius, half_height)}" material="{material}" contype="0" conaffinity="0"/>'
        )

    # -- output -----------------------------------------------------------------------------------
    def build(self, description: str = "") -> World:
        """The :class:`World` (MJCF text and assets)."""
        e = self.extent_m
        xml = "\n".join(
            [
                f'<mujoco model="{self.name}">',
                '  <compiler angle="radian"/>',
                f'  <statistic extent="{e:.6g}" center="0 0 0"/>',
                "  <visual>",
                '    <global offwidth="640" offheight="480"/>',
                '    <quality shadowsize="0" offsamples="0"/>',
                f'    <map znear="{self.near_m / e:.6g}" zfar="{self.far_m / e:.6g}"/>',
                f'    <headlight ambient="{_f(*self._ambient)}" '
                f'diffuse="{_f(*self._headlight_diffuse)}" specular="0 0 0" active="1"/>',
                '    <rgba haze="0 0 0 0"/>',
                "  </visual>",
                "  <asset>",
                *("    " + a for a in self._asset_xml),
                "  </asset>",
                "  <worldbody>",
                *("    " + g for g in self._body_xml),
                '    <body name="camera_rig" mocap="true" pos="0 0 0.3">',
                '      <camera name="eye" fovy="45"/>',
                "    </body>",
                "  </worldbody>",
                "</mujoco>",
            ]
        )
        return World(
            self.name, xml, dict(self._assets), e, description, tuple(self._walls),
            tuple(self._objects),
        )  # fmt: skip


# --------------------------------------------------------------------------------------------------
# Scenes
# --------------------------------------------------------------------------------------------------

PX_PER_M = 200  # texture resolution of walls: about the camera's at 3 m (fx ≈ 590 px)


def _room(
    sb: SceneBuilder, corners_cw: Sequence[tuple[float, float]], height: float,
    materials: Sequence[str], plot: bool = True,
) -> None:  # fmt: skip
    """Walls along a clockwise polygon (interior on the right of each edge)."""
    n = len(corners_cw)
    for i in range(n):
        sb.wall(
            corners_cw[i], corners_cw[(i + 1) % n], 0.0, height, materials[i % len(materials)],
            plot,
        )  # fmt: skip


def _mosaic_material(
    sb: SceneBuilder, name: str, length_m: float, height_m: float, seed: int
) -> str:
    w, h = max(64, int(length_m * PX_PER_M)), max(64, int(height_m * PX_PER_M))
    return sb.material(name, textures.mosaic(w, h, seed=seed, row_height_px=int(0.8 * PX_PER_M)))


def office() -> World:
    """Indoor room for the U-shaped teach path (≈13 m); see the module docstring."""
    W, H, Z = 7.6, 6.8, 2.5
    sb = SceneBuilder("office", extent_m=10.0, far_m=40.0)
    sb.lighting(ambient=0.4, headlight=0.45, overhead=0.45)
    floor = sb.material("floor", textures.floor_tiles(int(W * 128), int(H * 128), seed=15))
    ceiling = sb.material("ceiling", textures.paint(64, 64, (235, 235, 235)))
    sb.floor(floor, (W / 2, H / 2), (W / 2, H / 2))
    sb.ceiling(ceiling, (W / 2, H / 2), (W / 2, H / 2), Z)
    # Clockwise from the origin: west wall (x=0) going north, north wall, east wall, south wall.
    west = _mosaic_material(sb, "west", H, Z, seed=11)
    north_a = _mosaic_material(sb, "north_a", 5.5, Z, seed=12)
    plain = sb.material("plain", textures.paint(256, 128, (228, 224, 215), seed=3))
    east = _mosaic_material(sb, "east", H, Z, seed=13)
    south = _mosaic_material(sb, "south", W, Z, seed=14)
    sb.wall((0, 0), (0, H), 0, Z, west)
    sb.wall((0, H), (5.5, H), 0, Z, north_a)
    sb.wall((5.5, H), (W, H), 0, Z, plain)  # the feature-poor stretch ahead of leg 2
    sb.wall((W, H), (W, 0), 0, Z, east)
    sb.wall((W, 0), (0, 0), 0, Z, south)
    crate = sb.material("crate", textures.photo("chelsea"))
    cabinet = sb.material("cabinet", textures.photo("rocket"))
    bin_ = sb.material("bin", rgba=(0.25, 0.35, 0.6, 1.0))
    sb.box((3.6, 3.4, 0.45), (0.45, 0.45, 0.45), crate, yaw_rad=0.3)
    sb.box((7.25, 3.4, 0.7), (0.3, 0.6, 0.7), cabinet)
    sb.cylinder((1.0, 6.2, 0.4), 0.25, 0.4, bin_)
    return sb.build("indoor room with photo walls, objects and a plain stretch; U path ≈13 m")


def twin_walls() -> World:
    """Two identical textured walls in a plain room (thesis fig. 7.4); see the module docstring."""
    sb = SceneBuilder("twin_walls", extent_m=12.0, far_m=40.0)
    sb.lighting(ambient=0.4, headlight=0.45, overhead=0.45)
    floor = sb.material("floor", textures.paint(128, 128, (150, 146, 140), seed=5, shading=0.02))
    grey = sb.material("grey", textures.paint(256, 128, (200, 200, 198), seed=6, shading=0.02))
    sb.floor(floor, (2.0, -2.0), (8.0, 8.0))
    _room(sb, [(-6, -10), (-6, 6), (10, 6), (10, -10)], 3.0, [grey], plot=False)
    twin = _mosaic_material(sb, "twin", 2.4, 2.0, seed=21)  # one texture, used twice
    # Wall 1 faces -x at x = 3.0; wall 2 faces +y at y = -5.6 (both centred on the taught path).
    sb.wall((3.0, 1.2), (3.0, -1.2), 0.0, 2.0, twin)
    sb.wall((2.9, -5.6), (0.5, -5.6), 0.0, 2.0, twin)
    poster = _mosaic_material(sb, "poster", 3.0, 2.0, seed=22)
    sb.wall((7.5, -3.2), (7.5, -6.2), 0.0, 2.0, poster)
    # Two *different* panels beside the twins, placed alike relative to each: hidden from the
    # straight approaches, they come into view as the robot turns left in front of a twin, so
    # the double check after the turn can tell the walls apart (thesis 5.3, fig. 7.5).
    panel_a = sb.material("panel_a", textures.mosaic(200, 300, seed=23, names=("coins", "clock")))
    panel_b = sb.material(
        "panel_b", textures.mosaic(200, 300, seed=24, names=("chelsea", "astronaut"))
    )
    sb.poster((3.25, 1.6), (1.8, 0.0), 1.0, 1.5, panel_a)
    sb.poster((3.3, -5.85), (1.7, -4.4), 1.0, 1.5, panel_b)
    return sb.build("two identical textured walls in a plain room, to fool localization")


def harbor() -> World:
    """A lake with a boathouse and a far shore (thesis 7.2); see the module docstring."""
    sb = SceneBuilder("harbor", extent_m=100.0, near_m=0.05, far_m=400.0)
    sb.lighting(ambient=0.45, headlight=0.45)
    sb.sky(top=(0.35, 0.55, 0.85), horizon=(0.85, 0.9, 0.95))
    water = sb.material("water", textures.water(), texrepeat=(0.25, 0.25), texuniform=True)
    sb.floor(water, (0.0, 0.0), (250.0, 250.0))
    # Boathouse: opening towards -x at x = 12, back wall at x = 17, y in [-2, 2], 3 m high.
    # Its inside is darker than the outside (it has a roof): ×0.45 on the texture colour.
    dark = (0.45, 0.45, 0.45, 1.0)
    back = sb.material("bh_back", textures.mosaic(800, 600, seed=31), rgba=dark)
    left = sb.material("bh_left", textures.mosaic(1000, 600, seed=32), rgba=dark)
    right = sb.material("bh_right", textures.mosaic(1000, 600, seed=33), rgba=dark)
    planks = sb.material("bh_out", textures.photo("brick"), texrepeat=(0.5, 0.5), texuniform=True)
    sb.wall((17, 2), (17, -2), 0, 3, back)
    sb.wall((12, 2), (17, 2), 0, 3, left)
    sb.wall((17, -2), (12, -2), 0, 3, right)
    sb.wall((17, 2.05), (12, 2.05), 0, 3, planks)  # outer faces
    sb.wall((12, -2.05), (17, -2.05), 0, 3, planks)
    sb.wall((12, 3.5), (12, 2.05), 0, 3, planks)  # front facade beside the opening
    sb.wall((12, -2.05), (12, -3.5), 0, 3, planks)
    roof = sb.material("roof", textures.paint(64, 64, (90, 70, 60)))
    sb.box((14.5, 0.0, 3.1), (2.6, 3.6, 0.1), roof)
    # Far shore: buildings and hills 60-150 m away, textured with photographs.
    rng = np.random.default_rng(7)
    for i, bearing in enumerate(np.linspace(-2.6, 2.6, 14)):
        dist = float(rng.uniform(60.0, 150.0))
        width, height = float(rng.uniform(15.0, 35.0)), float(rng.uniform(6.0, 18.0))
        cx, cy = dist * math.cos(bearing), dist * math.sin(bearing)
        mat = sb.material(
            f"shore{i}", textures.mosaic(480, int(480 * height / width) + 8, seed=40 + i),
        )  # fmt: skip
        sb.box((cx, cy, height / 2), (1.5, width / 2, height / 2), mat, yaw_rad=float(bearing))
    return sb.build("lake with a boathouse (textured, darker inside) and a far shore at 60-150 m")


def mini() -> World:
    """A 4 m × 3 m room with three textured walls: the seconds-long CI closed loop."""
    sb = SceneBuilder("mini", extent_m=5.0, far_m=20.0)
    sb.lighting(ambient=0.4, headlight=0.45, overhead=0.45)
    floor = sb.material("floor", textures.floor_tiles(512, 384, seed=55))
    sb.floor(floor, (2.0, 0.0), (2.0, 1.5))
    front = _mosaic_material(sb, "front", 3.0, 2.0, seed=51)
    left = _mosaic_material(sb, "left", 4.0, 2.0, seed=52)
    right = _mosaic_material(sb, "right", 4.0, 2.0, seed=53)
    back = sb.material("back", textures.paint(128, 64, (220, 220, 215)))
    _room(sb, [(0, -1.5), (0, 1.5), (4, 1.5), (4, -1.5)], 2.0, [back, left, front, right])
    return sb.build("small room with three photo walls for the CI closed-loop test")


def with_mocap_box(
    world: World, name: str, half_size: Sequence[float], image: RGB, hidden: Sequence[float]
) -> World:
    """``world`` with a movable box: a mocap body ``name`` holding one textured, visual-only box
    geom of ``half_size`` whose centre the renderer places (:meth:`WorldRenderer.set_body`); it
    starts at ``hidden`` (out of sight). The rest of the scene is unchanged."""
    if f'body name="{name}"' in world.xml:
        raise InputError(f"the world already has a body {name!r}")
    fname = f"{name}.png"
    asset = (
        f'    <texture name="{name}" type="2d" file="{fname}"/>\n'
        f'    <material name="{name}" texture="{name}" rgba="1 1 1 1" specular="0" '
        'shininess="0" reflectance="0"/>\n'
    )
    body = (
        f'    <body name="{name}" mocap="true" pos="{_f(*hidden)}">\n'
        f'      <geom name="{name}_box" type="box" size="{_f(*half_size)}" material="{name}" '
        'contype="0" conaffinity="0"/>\n'
        "    </body>\n"
    )
    xml = world.xml.replace("  </asset>", asset + "  </asset>", 1)
    xml = xml.replace('    <body name="camera_rig"', body + '    <body name="camera_rig"', 1)
    assets = {**world.assets, fname: textures.png_bytes(image)}
    return World(world.name, xml, assets, world.extent_m, world.description, world.walls,
                 world.objects)  # fmt: skip


#: The scenes by name.
WORLDS: dict[str, Callable[[], World]] = {
    "office": office,
    "twin_walls": twin_walls,
    "harbor": harbor,
    "mini": mini,
}


def make_world(name: str) -> World:
    """Build the world ``name``: one of :data:`WORLDS`, or a procedural one named
    ``proc:KIND:SEED`` (see :mod:`snapnav.sim.procedural`) or ``harbor:SEED``
    (:mod:`snapnav.sim.procedural.harbors`)."""
    if name.startswith("proc:"):
        from snapnav.sim.procedural import world_from_name

        return world_from_name(name)
    if name.startswith("harbor:"):
        from snapnav.sim.procedural.harbors import harbor_world, parse_harbor_name

        return harbor_world(*parse_harbor_name(name))
    try:
        return WORLDS[name]()
    except KeyError:
        raise InputError(f"unknown world {name!r}; choose from {', '.join(WORLDS)}") from None

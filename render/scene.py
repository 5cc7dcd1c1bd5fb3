"""The pyrender scene of a camera-node chain, and its node cameras.

`ChainScene` holds the meshes (node enclosures, the robot, the yellow tether tube, the
pillars, the vessel's floor and walls), ONE offscreen renderer for every camera
(DOMAIN.md pitfalls: a second one breaks EGL), and a lamp that moves with the rendering
camera. `ChainScene.render` returns linear colour and metric depth in the camera's
*distorted* image: it renders an ideal pinhole view and warps it with the camera's
OpenCV distortion (`DistortionWarp`).

A camera pays only for what it can see: node bodies and tether segments farther than
`ChainScene.cull_radius_m` are taken out of the pyrender scene before the render, so
the cost of one view does not grow with the chain's length.
"""

from __future__ import annotations

import logging
import math
import threading

import cv2
import numpy as np

from camchain import constants
from camchain.camera import CameraModel
from camchain.errors import ConfigError, RenderError
from camchain.geometry import invert_pose, make_pose
from camchain.spec import ChainSpec, NodeSpec
from render.shapes import TetherShape
from render.warp import RAY_GRID_PX, DistortionWarp, _rays  # noqa: F401 - re-exported, as before

log = logging.getLogger(__name__)

EGL_FIX = (
    "install Mesa's EGL (Debian/Ubuntu: apt-get install libegl1 libegl-mesa0 "
    "libgl1-mesa-dri) or set PYOPENGL_PLATFORM=osmesa with libosmesa6"
)

# --- scene constants ----------------------------------------------------------------------
ROBOT_BOX_M = (0.25, 0.20, 0.15)  # length (node x), width (y), height (z)
TETHER_SEGMENT_M = 1.0  # the tether tube is split into pieces this long, for culling
TETHER_RING_STEP_M = 0.02  # tube ring spacing along the centreline
TETHER_RING_SIDES = 12
CULL_MARGIN_M = 1.0  # added to (VIEWS_AHEAD + 1) · spacing
#: Extra pinhole border when nodes' cameras differ (principal point σ 1 px, focal 0.3 %:
#: ≤ 5 px at the corners at 4 σ; 1640×1232 doubles it).
INTRINSICS_MARGIN_PX = 12
ZNEAR_M = 0.003  # the camera sits on its node's front face, 12 mm above the tether
#: Lamp at each camera (candela-like pyrender units): chosen so a mid-grey diffuse
#: surface 1 m in front of the camera renders at ≈ 0.2 full scale (linear).
LAMP_INTENSITY = 1.0
LAMP_INNER_CONE_RAD = math.radians(35.0)
LAMP_OUTER_CONE_RAD = math.radians(60.0)

# (base colour RGBA linear, metallic, roughness)
MATERIALS = {
    "sheath": ((1.0, 0.75, 0.02, 1.0), 0.0, 0.55),  # yellow polyurethane tether jacket
    "node": ((0.55, 0.56, 0.58, 1.0), 0.2, 0.5),  # anodised aluminium enclosure
    "robot": ((0.80, 0.80, 0.78, 1.0), 0.0, 0.6),  # white ROV frame
    "steel": ((0.35, 0.36, 0.38, 1.0), 0.3, 0.6),  # vessel walls, grey steel
    "floor": ((0.10, 0.09, 0.08, 1.0), 0.0, 0.9),  # dark sediment-covered floor
    "pillar": ((0.45, 0.45, 0.43, 1.0), 0.0, 0.8),  # concrete pedestal
}

#: pyrender cameras look down −z with y up; our optical frame is x right, y down,
#: z forward (OpenCV): gl_from_cv flips y and z.
GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])


def _import_pyrender():  # type: ignore[no-untyped-def]
    """Import pyrender (EGL is selected in render/__init__), or raise `RenderError`."""
    try:
        import pyrender
    except Exception as exc:  # noqa: BLE001 - any GL import failure means "no GL"
        raise RenderError(f"cannot load OpenGL for rendering ({exc}); {EGL_FIX}") from exc
    return pyrender


# --- one renderer per process ----------------------------------------------------------
class _RendererHolder:
    """The process's single OffscreenRenderer, shared and reference-counted.

    EGL broke here when two renderers lived at once (DOMAIN.md), so every `ChainScene`
    (and any other user, e.g. the calibration tool) borrows this one, and the last
    `release` calls ``delete()`` once. Its GL context belongs to the thread that made it
    (another thread's draw fails with EGL_BAD_ACCESS: a Dask worker with two threads
    runs two trials at once), so one thread at a time holds it, from its first
    `acquire` to its last `release`; other threads wait.
    """

    renderer = None
    users = 0
    lock = threading.RLock()

    @classmethod
    def acquire(cls, width: int, height: int):  # type: ignore[no-untyped-def]
        cls.lock.acquire()
        try:
            pyrender = _import_pyrender()
            if cls.renderer is None:
                try:
                    cls.renderer = pyrender.OffscreenRenderer(width, height)
                except Exception as exc:  # noqa: BLE001 - EGL/GL errors come in many types
                    raise RenderError(f"cannot create an offscreen OpenGL context ({exc}); {EGL_FIX}") from exc
        except BaseException:
            cls.lock.release()
            raise
        cls.users += 1
        return cls.renderer

    @classmethod
    def release(cls) -> None:
        try:
            cls.users -= 1
            if cls.users <= 0 and cls.renderer is not None:
                renderer, cls.renderer, cls.users = cls.renderer, None, 0
                renderer.delete()
        finally:
            cls.lock.release()


#: Multisample anti-aliasing: pyrender rasterises 4 samples per pixel (its fixed
#: choice), the pixel's area integral at silhouettes; on Mesa's llvmpipe that is more
#: than half the raster time. 0 samples point-samples the pixel centre (aliased edges).
MSAA_SAMPLES = 4


def use_msaa_samples(renderer, samples: int) -> None:  # type: ignore[no-untyped-def]
    """Make ``renderer`` (a pyrender.OffscreenRenderer) rasterise ``samples`` per pixel
    (0 or pyrender's 4) from its next render on: its framebuffer is rebuilt with that
    many (pyrender fixes 4 in ``_configure_main_framebuffer``)."""
    import pyrender.renderer as gl_renderer

    if samples not in (0, MSAA_SAMPLES):
        raise ConfigError(f"MSAA samples must be 0 or {MSAA_SAMPLES}, got {samples!r}")
    inner = renderer._renderer
    if inner is None or getattr(inner, "_camchain_samples", MSAA_SAMPLES) == samples:
        return
    original = gl_renderer.glRenderbufferStorageMultisample

    def configure() -> None:
        gl_renderer.glRenderbufferStorageMultisample = lambda target, _, *rest: original(target, samples, *rest)
        try:
            type(inner)._configure_main_framebuffer(inner)
        finally:
            gl_renderer.glRenderbufferStorageMultisample = original

    inner._delete_main_framebuffer()  # rebuilt by the next render, with ``samples``
    inner._configure_main_framebuffer = configure
    inner._camchain_samples = samples


def acquire_renderer(width: int, height: int):  # type: ignore[no-untyped-def]
    """Borrow the process-wide `pyrender.OffscreenRenderer`; pair with `release_renderer`.

    Set ``viewport_width``/``viewport_height`` before each render if you share it.
    """
    return _RendererHolder.acquire(width, height)


def release_renderer() -> None:
    """Give the renderer back; the last user's release deletes it."""
    _RendererHolder.release()


_WARPS: dict[tuple, DistortionWarp] = {}


def _shared_warp(camera: CameraModel, margin_px: int) -> DistortionWarp:
    """`DistortionWarp.for_camera`, computed once per camera model and margin in a process
    (every scene of a sweep renders through the same lens); its maps are read-only."""
    key = (camera.size, camera.fx, camera.fy, camera.cx, camera.cy, tuple(np.asarray(camera.dist, float)),
           camera.name, margin_px)
    if key not in _WARPS:
        if len(_WARPS) >= 8:
            _WARPS.pop(next(iter(_WARPS)))
        warp = DistortionWarp.for_camera(camera, margin_px=margin_px)
        for array in (warp.map_u, warp.map_v, warp.ray_norm):
            array.flags.writeable = False
        _WARPS[key] = warp
    return _WARPS[key]


# --- meshes ------------------------------------------------------------------------------
def _material(pyrender, name: str):  # type: ignore[no-untyped-def]
    colour, metallic, roughness = MATERIALS[name]
    return pyrender.MetallicRoughnessMaterial(
        baseColorFactor=colour, metallicFactor=metallic, roughnessFactor=roughness, name=name
    )


def _node_body_mesh(node: NodeSpec, is_robot: bool):  # type: ignore[no-untyped-def]
    """Trimesh of a node in its own frame: a cylinder along x, or the robot's box."""
    import trimesh

    if is_robot:
        # The box sits in front of the LED plate: its back face carries the LEDs (2 mm
        # proud); LEDs set further back (a non-planar design) stand on standoffs behind it.
        back_x = float(node.led_positions_in_node[:, 0].max()) + constants.LED_PROUD_M
        length, width, height = ROBOT_BOX_M
        box = trimesh.creation.box((length, width, height))
        box.apply_translation([back_x + length / 2.0, 0.0, 0.0])
        return box
    cylinder = trimesh.creation.cylinder(radius=node.body_radius_m, height=node.body_length_m, sections=32)
    # trimesh's cylinder is along z; the enclosure is coaxial with the node's x axis.
    cylinder.apply_transform(make_pose(np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]]), np.zeros(3)))
    return cylinder


def _tube_mesh(points: np.ndarray, frames: np.ndarray, radius_m: float):  # type: ignore[no-untyped-def]
    """A tube (no end caps) through (K, 3) centre points with (K, 4, 4) frames (x = tangent)."""
    import trimesh

    phi = np.linspace(0.0, 2.0 * np.pi, TETHER_RING_SIDES, endpoint=False)
    ring = np.column_stack([np.cos(phi), np.sin(phi)]) * radius_m  # in (y, z) of each frame
    y_axes, z_axes = frames[:, :3, 1], frames[:, :3, 2]
    vertices = points[:, None, :] + ring[None, :, 0:1] * y_axes[:, None, :] + ring[None, :, 1:2] * z_axes[:, None, :]
    k, s = len(points), TETHER_RING_SIDES
    i, j = np.meshgrid(np.arange(k - 1), np.arange(s), indexing="ij")
    a = i * s + j
    b = i * s + (j + 1) % s
    c = a + s
    d = b + s
    faces = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    return trimesh.Trimesh(vertices.reshape(-1, 3), faces, process=False)


def _vessel_meshes(shape: TetherShape):  # type: ignore[no-untyped-def]
    """Floor and four walls of the vessel as thin boxes: [(trimesh, material name)]."""
    import trimesh

    if shape.vessel is None:
        return []
    vessel = shape.vessel
    (x0, x1), (y0, y1) = vessel.x_range_m, vessel.y_range_m
    z0, z1 = vessel.floor_z_m, vessel.ceiling_z_m
    t = 0.05
    xc, yc, zc = (x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2
    boxes = [
        ((x1 - x0, y1 - y0, t), (xc, yc, z0 - t / 2), "floor"),
        ((t, y1 - y0, z1 - z0), (x0 - t / 2, yc, zc), "steel"),
        ((t, y1 - y0, z1 - z0), (x1 + t / 2, yc, zc), "steel"),
        ((x1 - x0, t, z1 - z0), (xc, y0 - t / 2, zc), "steel"),
        ((x1 - x0, t, z1 - z0), (xc, y1 + t / 2, zc), "steel"),
    ]
    out = []
    for extents, centre, material in boxes:
        box = trimesh.creation.box(extents)
        box.apply_translation(centre)
        out.append((box, material))
    return out


def _pillar_meshes(shape: TetherShape):  # type: ignore[no-untyped-def]
    import trimesh

    out = []
    for pillar in shape.pillars:
        height = pillar.z_max_m - pillar.z_min_m
        cylinder = trimesh.creation.cylinder(radius=pillar.radius_m, height=height, sections=64)
        cylinder.apply_translation([pillar.centre_xy_m[0], pillar.centre_xy_m[1], pillar.z_min_m + height / 2])
        out.append(cylinder)
    return out


def range_from_depth(depth_m: np.ndarray, ray_norm: np.ndarray) -> np.ndarray:
    """(H, W) z-depth -> (H, W) range along each pixel's ray (0 stays 0 = no hit)."""
    return (np.asarray(depth_m, dtype=np.float32) * ray_norm).astype(np.float32)


class ChainScene:
    """A chain's pyrender scene and one renderer for all of its node cameras.

    Parameters
    ----------
    chain : ChainSpec
    shape : TetherShape
        The tether centreline, pillars and vessel.
    world_from_node : (N, 4, 4) float
        Pose of every node (N = chain.node_count), metres.
    cull_radius_m : float or None
        Node bodies and tether segments farther than this from the rendering camera are
        left out. Default (VIEWS_AHEAD + 1) · spacing + CULL_MARGIN_M.
    msaa_samples : int
        Raster samples per pixel: `MSAA_SAMPLES` (4, pyrender's) or 0 (no anti-aliasing:
        about twice the raster speed on llvmpipe, silhouettes aliased; `use_msaa_samples`).

    Use as a context manager, or call `close` once when done.
    """

    def __init__(
        self,
        chain: ChainSpec,
        shape: TetherShape,
        world_from_node: np.ndarray,
        *,
        cull_radius_m: float | None = None,
        cameras: dict[int, CameraModel] | None = None,
        msaa_samples: int = MSAA_SAMPLES,
    ) -> None:
        if msaa_samples not in (0, MSAA_SAMPLES):
            raise ConfigError(f"msaa_samples must be 0 or {MSAA_SAMPLES}, got {msaa_samples!r}")
        self.msaa_samples = int(msaa_samples)
        world_from_node = np.asarray(world_from_node, dtype=float)
        if world_from_node.shape != (chain.node_count, 4, 4):
            raise ConfigError(
                f"world_from_node must be ({chain.node_count}, 4, 4), got {world_from_node.shape}"
            )
        self.chain = chain
        self.shape = shape
        self.world_from_node = world_from_node
        self.camera = chain.camera
        self.cull_radius_m = (
            float(cull_radius_m)
            if cull_radius_m is not None
            else (constants.VIEWS_AHEAD + 1) * chain.spacing_m + CULL_MARGIN_M
        )
        # Per-node cameras as built (render.hardware: focal length and principal point
        # off the calibration) share one pinhole render, with room for their shifts.
        self._cameras = dict(cameras or {})
        self.warp = _shared_warp(self.camera, 3 + (INTRINSICS_MARGIN_PX if cameras else 0))
        self._warps: dict[int, DistortionWarp] = {}
        pyrender = _import_pyrender()
        self._pyrender = pyrender
        self._scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[0.0, 0.0, 0.0])
        self._build_static(pyrender)
        self._build_chain(pyrender)
        pin = self.warp.pinhole
        # pyrender's principal point is in GL window coordinates, whose pixel centres sit
        # at +0.5 from OpenCV's: pass cx + 0.5, cy + 0.5.
        self._gl_camera = pyrender.IntrinsicsCamera(
            pin.fx, pin.fy, pin.cx + 0.5, pin.cy + 0.5, znear=ZNEAR_M, zfar=100.0
        )
        self._camera_node = self._scene.add(self._gl_camera, pose=np.eye(4))
        lamp = pyrender.SpotLight(
            color=np.ones(3), intensity=LAMP_INTENSITY,
            innerConeAngle=LAMP_INNER_CONE_RAD, outerConeAngle=LAMP_OUTER_CONE_RAD,
        )
        self._lamp_node = self._scene.add(lamp, pose=np.eye(4))
        self._renderer = acquire_renderer(pin.width, pin.height)
        self._closed = False
        self.last_visible_count = 0

    # --- building ---------------------------------------------------------------------
    def _build_static(self, pyrender) -> None:  # type: ignore[no-untyped-def]
        self._static_corners = [np.zeros(3)]
        for mesh, material in _vessel_meshes(self.shape):
            self._scene.add(pyrender.Mesh.from_trimesh(mesh, material=_material(pyrender, material), smooth=False))
            self._static_corners.append(mesh.bounds)
        for mesh in _pillar_meshes(self.shape):
            self._scene.add(pyrender.Mesh.from_trimesh(mesh, material=_material(pyrender, "pillar"), smooth=True))
            self._static_corners.append(mesh.bounds)
        bounds = np.vstack([np.atleast_2d(b) for b in self._static_corners] + [self.shape.points_m])
        lo, hi = bounds.min(axis=0), bounds.max(axis=0)
        self._scene_corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )

    def _build_chain(self, pyrender) -> None:  # type: ignore[no-untyped-def]
        """Chain meshes as detached pyrender nodes with bounding spheres, for culling: the
        node bodies once, the tether tube along the current shape (`_place_tether`)."""
        self._chain_nodes = []  # pyrender.Node, not yet in the scene: the bodies, then the tube's pieces
        self._body_spheres = []  # (centre in the node's frame, radius)
        self._materials = {name: _material(pyrender, name) for name in ("node", "robot", "sheath")}
        bodies: dict[tuple, tuple] = {}  # one mesh (one GL upload) and sphere per body shape
        for k, node in enumerate(self.chain.nodes):
            is_robot = k == self.chain.robot_id
            key = (is_robot, node.body_radius_m, node.body_length_m) + (
                tuple(node.led_positions_in_node[:, 0]) if is_robot else ())
            if key not in bodies:
                body = _node_body_mesh(node, is_robot)
                mesh = pyrender.Mesh.from_trimesh(body, material=self._materials["robot" if is_robot else "node"],
                                                  smooth=False)
                bodies[key] = mesh, (body.bounding_sphere.primitive.center, float(body.bounding_sphere.primitive.radius))
            mesh, sphere = bodies[key]
            self._chain_nodes.append(pyrender.Node(mesh=mesh, matrix=self.world_from_node[k]))
            self._body_spheres.append(sphere)
        self._in_scene = np.zeros(len(self._chain_nodes), dtype=bool)
        self._place_tether()

    def _place_tether(self) -> None:
        """The tether tube along ``self.shape`` in ~1 m pieces (rings every
        TETHER_RING_STEP_M, rotation-minimising frames), and every culling sphere."""
        bodies = self.chain.node_count
        for k in np.flatnonzero(self._in_scene[bodies:]):  # the old tube leaves the scene
            self._scene.remove_node(self._chain_nodes[bodies + k])
        del self._chain_nodes[bodies:]
        centres = [pose[:3, :3] @ c + pose[:3, 3] for pose, (c, _) in zip(self.world_from_node, self._body_spheres)]
        radii = [r for _, r in self._body_spheres]
        length = self.shape.length_m
        pieces = max(1, int(round(length / TETHER_SEGMENT_M)))
        edges = np.linspace(0.0, length, pieces + 1)
        per_piece = max(2, int(math.ceil((edges[1] - edges[0]) / TETHER_RING_STEP_M)) + 1)
        s_all = np.concatenate([np.linspace(a, b, per_piece) for a, b in zip(edges[:-1], edges[1:])])
        frames_all = self.shape.node_poses(s_all)
        self._tube_frames = [frames_all[p * per_piece:(p + 1) * per_piece] for p in range(pieces)]
        for frames in self._tube_frames:  # each piece's mesh is built when a camera first sees it (`_cull`)
            self._chain_nodes.append(None)
            points = frames[:, :3, 3]
            centre = points.mean(axis=0)
            centres.append(centre)
            radii.append(float(np.linalg.norm(points - centre, axis=1).max()) + constants.TETHER_RADIUS_M)
        self._chain_centres = np.array(centres)
        self._chain_radii = np.array(radii)
        self._in_scene = np.concatenate([self._in_scene[:bodies], np.zeros(pieces, dtype=bool)])

    def move_chain(self, shape: TetherShape, world_from_node: np.ndarray) -> None:
        """Put the chain on another shape: the same chain at another time (asynchronous
        capture renders each camera at its own, `render.simulate.simulate_chain`). The
        pillars and vessel stay; the node bodies move, the tether tube is rebuilt.

        world_from_node : (N, 4, 4) float, every node's pose on ``shape``, metres
        """
        world_from_node = np.asarray(world_from_node, dtype=float)
        if world_from_node.shape != (self.chain.node_count, 4, 4):
            raise ConfigError(f"world_from_node must be ({self.chain.node_count}, 4, 4), got {world_from_node.shape}")
        self.shape, self.world_from_node = shape, world_from_node
        for k, pose in enumerate(world_from_node):
            if self._in_scene[k]:
                self._scene.set_pose(self._chain_nodes[k], pose)
            else:
                self._chain_nodes[k].matrix = pose
        self._place_tether()

    # --- rendering --------------------------------------------------------------------
    def world_from_cam(self, node_id: int) -> np.ndarray:
        """(4, 4) pose of node ``node_id``'s camera optical frame (OpenCV) in the world."""
        node = self._node(node_id)
        if node.node_from_cam is None:
            raise ConfigError(f"node {node_id} has no camera")
        return self.world_from_node[node_id] @ node.node_from_cam

    def camera_of(self, node_id: int) -> CameraModel:
        """The camera of node ``node_id`` as built (the chain's own unless given)."""
        return self._cameras.get(node_id, self.camera)

    def warp_of(self, node_id: int) -> DistortionWarp:
        """The warp from the shared pinhole render to node ``node_id``'s image."""
        if node_id not in self._cameras:
            return self.warp
        if node_id not in self._warps:
            self._warps[node_id] = DistortionWarp.for_camera(self._cameras[node_id], pinhole=self.warp.pinhole)
        return self._warps[node_id]

    def _node(self, node_id: int) -> NodeSpec:
        if not 0 <= node_id < self.chain.node_count:
            raise ConfigError(f"node id {node_id} is not in the chain (0..{self.chain.node_count - 1})")
        return self.chain.nodes[node_id]

    def _cull(self, cam_position: np.ndarray) -> None:
        distance = np.linalg.norm(self._chain_centres - cam_position, axis=1) - self._chain_radii
        wanted = distance <= self.cull_radius_m
        for k in np.flatnonzero(wanted != self._in_scene):
            if wanted[k]:
                if self._chain_nodes[k] is None:  # a tether piece not built yet
                    tube = _tube_mesh(self._tube_frames[k - self.chain.node_count][:, :3, 3],
                                      self._tube_frames[k - self.chain.node_count], constants.TETHER_RADIUS_M)
                    mesh = self._pyrender.Mesh.from_trimesh(tube, material=self._materials["sheath"], smooth=True)
                    self._chain_nodes[k] = self._pyrender.Node(mesh=mesh, matrix=np.eye(4))
                self._scene.add_node(self._chain_nodes[k])
            else:
                self._scene.remove_node(self._chain_nodes[k])
        self._in_scene = wanted
        self.last_visible_count = int(wanted.sum())

    def render(self, node_id: int) -> tuple[np.ndarray, np.ndarray]:
        """Render the view of node ``node_id``'s camera.

        Returns
        -------
        colour_linear : (H, W, 3) float32 in [0, 1], linear radiance at the surfaces in
            full-scale units (before the water model), distorted image
        depth_m : (H, W) float32, z-depth along the optical axis in metres, 0 = no hit
        """
        if self._closed:
            raise RenderError("ChainScene is closed")
        world_from_cam = self.world_from_cam(node_id)
        cam_position = world_from_cam[:3, 3]
        self._cull(cam_position)
        far = float(np.linalg.norm(self._scene_corners - cam_position, axis=1).max()) + 1.0
        self._gl_camera.zfar = far
        pose_gl = world_from_cam @ GL_FROM_CV
        self._scene.set_pose(self._camera_node, pose_gl)
        self._scene.set_pose(self._lamp_node, pose_gl)
        pin = self.warp.pinhole
        renderer = self._renderer
        renderer.viewport_width, renderer.viewport_height = pin.width, pin.height
        try:
            use_msaa_samples(renderer, self.msaa_samples)  # the renderer is shared: set it each view
            colour_u8, depth = renderer.render(self._scene)
        except Exception as exc:  # noqa: BLE001 - GL errors come in many types
            raise RenderError(f"rendering failed ({exc}); {EGL_FIX}") from exc
        # pyrender writes colour gamma-encoded (pow 1/2.2) in 8 bits: undo it.
        colour = cv2.LUT(np.ascontiguousarray(colour_u8), _LINEAR_FROM_GAMMA)  # = _LINEAR_FROM_GAMMA[colour_u8]
        return self.warp_of(node_id).warp(colour, np.ascontiguousarray(depth, dtype=np.float32))

    def range_m(self, depth_m: np.ndarray, node_id: int | None = None) -> np.ndarray:
        """(H, W) range along each pixel's ray from a `render` depth (0 = no hit) of node
        ``node_id``'s camera (None: the chain's camera)."""
        return range_from_depth(depth_m, (self.warp if node_id is None else self.warp_of(node_id)).ray_norm)

    def cam_from_world(self, node_id: int) -> np.ndarray:
        return invert_pose(self.world_from_cam(node_id))

    # --- lifetime -----------------------------------------------------------------------
    def close(self) -> None:
        """Release the renderer (deleted once, by its last user). Idempotent."""
        if not self._closed:
            self._closed = True
            release_renderer()

    def __enter__(self) -> ChainScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_LINEAR_FROM_GAMMA = ((np.arange(256, dtype=np.float32) / 255.0) ** 2.2).astype(np.float32)

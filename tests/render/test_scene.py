"""The pyrender chain scene and the simulator (needs EGL; small scenes, 320×240)."""

import numpy as np
import pytest

from camchain import constants
from camchain.camera import CameraModel, rpi_v2_camera
from camchain.errors import RenderError
from camchain.geometry import invert_pose, transform_points
from camchain.spec import DEFAULT_DESIGN, ChainSpec, NodeSpec, default_node_spec
from render import scene as scene_mod
from render.scene import ChainScene, DistortionWarp
from render.shapes import make_shape
from render.simulate import leds_in_view, link_reasons, render_view, simulate_chain
from render.water import WaterModel, apply_sensor, apply_water

SIZE = (320, 240)


def _dim_nodes(count, intensity, design):
    """Default nodes with dimmer LEDs, so an LED 1 m away does not saturate."""
    nodes = []
    for k in range(count):
        spec = default_node_spec(k, is_robot=(k == count - 1), design=design)
        nodes.append(
            NodeSpec(spec.led_positions_in_node, spec.led_colours, spec.node_from_cam, led_intensity=intensity)
        )
    return tuple(nodes)


def _chain(camera, led_intensity=None, length=4.0, design=DEFAULT_DESIGN):
    chain = ChainSpec(length_m=length, camera=camera, design=design)
    if led_intensity is None:
        return chain
    return ChainSpec(length_m=length, camera=camera, nodes=_dim_nodes(chain.node_count, led_intensity, design),
                     design=design)


@pytest.fixture(scope="module")
def straight_scene():
    # The thesis's face-on 28 mm ring, which the node ahead hides on a straight run
    # (ring70-peek's node two ahead peeks past it: tests/camchain/test_designs.py).
    chain = _chain(rpi_v2_camera(SIZE), led_intensity=0.25, design="ring28")
    shape = make_shape("straight", chain.length_m)
    with ChainScene(chain, shape, shape.node_poses(chain.arc_lengths_m)) as scene:
        yield scene


def _rim_pixels(scene, cam_node, node_id):
    """Projected left/right rim of a node's back face at its centre row, and its depth."""
    node = scene.chain.nodes[node_id]
    back = -node.body_length_m / 2.0
    points = np.array([[back, 0, 0], [back, node.body_radius_m, 0], [back, -node.body_radius_m, 0]])
    in_cam = transform_points(invert_pose(scene.world_from_cam(cam_node)),
                              transform_points(scene.world_from_node[node_id], points))
    return scene.camera.project(in_cam), in_cam[0, 2]


def _face_columns(depth, row, face_depth):
    face = np.abs(depth[row] - face_depth) < 0.01
    cols = np.flatnonzero(face)
    return cols.min(), cols.max()


def test_pinhole_render_matches_the_camera_model_to_a_pixel():
    camera = CameraModel(SIZE[0], SIZE[1], 400.0, 400.0, 159.5, 119.5)  # ideal pinhole
    chain = _chain(camera)
    shape = make_shape("straight", chain.length_m)
    with ChainScene(chain, shape, shape.node_poses(chain.arc_lengths_m)) as scene:
        colour, depth = scene.render(0)
        uv, face_depth = _rim_pixels(scene, 0, 1)
        lo, hi = _face_columns(depth, int(round(uv[0, 1])), face_depth)
    # The rim at u = 145.86 / 173.14: pixel centres inside are 146..173.
    assert lo == int(np.ceil(uv[1, 0])) and hi == int(np.floor(uv[2, 0]))
    assert colour.dtype == np.float32 and colour.shape == (SIZE[1], SIZE[0], 3)
    assert 0.0 <= colour.min() and colour.max() <= 1.0
    # depth 0 means no surface on that ray (open water round the chain: 12 % of this view).
    no_hit = depth == 0.0
    assert depth.dtype == np.float32 and np.all(depth >= 0.0)
    assert 0.02 < no_hit.mean() < 0.5
    assert colour[no_hit].max() < 0.01  # nothing lit there


def test_distorted_render_matches_the_camera_model(straight_scene):
    scene = straight_scene
    colour, depth = scene.render(0)
    uv, face_depth = _rim_pixels(scene, 0, 1)
    lo, hi = _face_columns(depth, int(round(uv[0, 1])), face_depth)
    assert abs(lo - uv[1, 0]) < 1.0 and abs(hi - uv[2, 0]) < 1.0
    # The yellow tether is in view (R and G high, B low) below the next node.
    tether = (colour[..., 0] > 0.3) & (colour[..., 1] > 0.2) & (colour[..., 2] < 0.5 * colour[..., 1])
    assert tether[SIZE[1] // 2:].mean() > 0.02


def test_pinhole_render_covers_the_distorted_image():
    camera = rpi_v2_camera(SIZE)
    warp = DistortionWarp.for_camera(camera)
    assert warp.map_u.min() >= 0 and warp.map_u.max() <= warp.pinhole.width - 1
    assert warp.map_v.min() >= 0 and warp.map_v.max() <= warp.pinhole.height - 1
    corner = camera.unproject(np.array([[0.0, 0.0]]))[0]
    assert warp.ray_norm[0, 0] == pytest.approx(np.linalg.norm(corner), rel=1e-5)


def test_warp_sends_every_pixel_to_its_ray():
    # A pinhole "image" whose value is the normalised ray coordinate (x, y) itself: after
    # the warp, each distorted pixel must hold the ray CameraModel.unproject gives it.
    camera = rpi_v2_camera(SIZE)
    warp = DistortionWarp.for_camera(camera)
    pin = warp.pinhole
    v, u = np.indices((pin.height, pin.width), dtype=np.float32)
    rays = np.stack([(u - pin.cx) / pin.fx, (v - pin.cy) / pin.fy, np.ones_like(u)], axis=2)
    warped, depth = warp.warp(rays.astype(np.float32), np.ones((pin.height, pin.width), np.float32))
    pixels = np.array([[0.0, 0.0], [319.0, 0.0], [0.0, 239.0], [319.0, 239.0], [80.0, 200.0], [159.0, 119.0]])
    expected = camera.unproject(pixels)
    for (pu, pv), ray in zip(pixels.astype(int), expected):
        np.testing.assert_allclose(warped[pv, pu, :2], ray[:2], atol=1e-4)  # remap weights are 1/32 px
    assert np.all(depth == 1.0)  # the pinhole view covers the whole distorted image


def test_straight_tether_hides_the_node_after_next(straight_scene):
    scene = straight_scene
    _, depth = scene.render(0)
    truth = leds_in_view(scene, 0, depth)
    assert set(truth.node_ids[truth.visible]) == {1}
    assert np.sum(truth.node_ids == 1) == 3
    assert np.all(~truth.for_node(2).visible) and len(truth.for_node(2).node_ids) == 3


def _local_peak(image, uv, channel, half=3, subtract_border=False):
    u0, v0 = np.round(uv).astype(int)
    win = image[v0 - half:v0 + half + 1, u0 - half:u0 + half + 1, channel].astype(float)
    border = np.concatenate([win[0], win[-1], win[1:-1, 0], win[1:-1, -1]])
    signal = np.clip(win - (np.median(border) if subtract_border else 0.0), 0.0, None)
    v, u = np.indices(win.shape)
    centroid = np.array([(u * signal).sum(), (v * signal).sum()]) / signal.sum() + [u0 - half, v0 - half]
    return signal.max(), centroid


def test_rendered_leds_appear_at_their_pixels_and_occluded_ones_do_not(straight_scene):
    scene = straight_scene
    water = WaterModel(0.0)
    image, truth, _ = render_view(scene, 0, water, np.random.default_rng(1))
    assert image.dtype == np.uint8 and image.shape == (SIZE[1], SIZE[0], 3)
    # The same view without LEDs and with the same noise draws: the difference is the
    # LEDs alone (the lit node face right behind them is not flat at this resolution).
    colour, depth = scene.render(0)
    no_leds = apply_sensor(apply_water(colour, scene.range_m(depth), water), np.random.default_rng(1))
    leds_only = np.clip(image.astype(float) - no_leds.astype(float), 0.0, None)
    assert np.any(truth.visible) and np.any(~truth.visible)
    for k in np.flatnonzero(truth.visible):
        channel = int(np.argmax(truth.intensity_rgb[k]))
        peak, centroid = _local_peak(leds_only, truth.pixels_uv[k], channel)
        assert peak > 60
        assert np.linalg.norm(centroid - truth.pixels_uv[k]) < 0.5
    # Behind node 1 (honest occlusion): nothing is drawn anywhere near those LEDs.
    checked = 0
    for k in np.flatnonzero(~truth.visible):
        u, v = np.round(truth.pixels_uv[k]).astype(int)
        window = leds_only[v - 1:v + 2, u - 1:u + 2]
        near_visible = np.min(np.linalg.norm(truth.pixels_uv[truth.visible] - truth.pixels_uv[k], axis=1))
        if near_visible > 4.0:
            assert window.max() <= 2.0  # rounding of a changed noise sigma only
            checked += 1
    assert checked >= 2


def test_turbidity_dims_the_leds(straight_scene):
    scene = straight_scene
    peaks = []
    for turbidity in (0.0, 1.0, 3.0):
        image, truth, _ = render_view(scene, 0, WaterModel(turbidity), np.random.default_rng(2))
        k = int(np.flatnonzero(truth.visible & (truth.led_index == 0))[0])  # node 1's top green LED
        peaks.append(_local_peak(image, truth.pixels_uv[k], 1, subtract_border=True)[0])
    assert peaks[0] > peaks[1] > peaks[2]


def test_far_nodes_are_culled():
    chain = _chain(rpi_v2_camera((160, 120)), length=20.0)
    shape = make_shape("s-curve", chain.length_m)
    with ChainScene(chain, shape, shape.node_poses(chain.arc_lengths_m)) as scene:
        scene.render(0)
        near = scene.last_visible_count
        scene.render(10)
        assert scene.last_visible_count <= 2 * near + 2  # both sides of a mid-chain camera
    total = chain.node_count + int(round(chain.length_m / scene_mod.TETHER_SEGMENT_M))
    assert near < total / 2
    assert scene.cull_radius_m == pytest.approx((constants.VIEWS_AHEAD + 1) * 1.0 + scene_mod.CULL_MARGIN_M)


def test_simulate_chain_is_deterministic_and_complete():
    chain = _chain(rpi_v2_camera((160, 120)), length=3.0)
    shape = make_shape("s-curve", chain.length_m)
    water = WaterModel(0.3)
    a = simulate_chain(chain, shape, water, np.random.default_rng(5), progress=False)
    b = simulate_chain(chain, shape, water, np.random.default_rng(5), progress=False)
    assert [f.node_id for f in a.frames] == chain.camera_ids() == list(a.led_truth)
    for fa, fb in zip(a.frames, b.frames):
        np.testing.assert_array_equal(fa.image_rgb, fb.image_rgb)
    assert a.truth.world_from_node.shape == (chain.node_count, 4, 4)
    assert a.timings_s["render"] > 0
    assert len(a.led_truth[0].node_ids) >= 3
    assert all(i in a.led_truth and j > i for i, j in a.link_truth)


def test_missing_gl_is_a_render_error_naming_the_fix(monkeypatch):
    class NoGL:
        class OffscreenRenderer:
            def __init__(self, *args):
                raise RuntimeError("EGL_NOT_INITIALIZED")

    monkeypatch.setattr(scene_mod._RendererHolder, "renderer", None)
    monkeypatch.setattr(scene_mod._RendererHolder, "users", 0)
    monkeypatch.setattr(scene_mod, "_import_pyrender", lambda: NoGL)
    with pytest.raises(RenderError, match="libegl1 libegl-mesa0 libgl1-mesa-dri"):
        scene_mod.acquire_renderer(64, 48)


def test_link_truth_says_why_a_node_cannot_be_seen(straight_scene):
    scene = straight_scene
    _, depth = scene.render(0)
    reasons = link_reasons(0, leds_in_view(scene, 0, depth, WaterModel(0.0)), scene.chain.node_count)
    assert (0, 1) not in reasons  # node 1 is in plain view
    assert reasons[(0, 2)] == "occluded (0 of 3 LEDs visible)"  # straight: behind node 1
    # In very turbid water node 1 is still unhidden but too faint.
    faint = link_reasons(0, leds_in_view(scene, 0, depth, WaterModel(8.0)), scene.chain.node_count)
    assert faint[(0, 1)] == "too faint"


def test_two_scenes_share_one_renderer(straight_scene):
    # DOMAIN.md: a second OffscreenRenderer breaks EGL, so every scene borrows one.
    other_chain = _chain(rpi_v2_camera((160, 120)), length=3.0)
    shape = make_shape("arc", other_chain.length_m)
    first_colour, first_depth = straight_scene.render(0)
    with ChainScene(other_chain, shape, shape.node_poses(other_chain.arc_lengths_m)) as other:
        assert other._renderer is straight_scene._renderer
        small_colour, _ = other.render(0)
        again_colour, again_depth = straight_scene.render(0)
    assert small_colour.shape == (120, 160, 3)
    np.testing.assert_array_equal(again_depth, first_depth)
    np.testing.assert_array_equal(again_colour, first_colour)
    assert scene_mod._RendererHolder.users >= 1  # the module's scene still holds it


def test_simulate_chain_rejects_bad_input():
    from camchain.errors import ConfigError

    chain = _chain(rpi_v2_camera((160, 120)), length=3.0)
    shape = make_shape("helix", chain.length_m)  # its polyline runs a hair short: accepted
    with pytest.raises(ConfigError, match="Generator"):
        simulate_chain(chain, shape, WaterModel(0.3), 42, progress=False)
    with pytest.raises(ConfigError, match="no camera"):
        simulate_chain(chain, shape, WaterModel(0.3), np.random.default_rng(0), progress=False,
                       camera_ids=[chain.robot_id])
    with pytest.raises(ConfigError, match="shorter"):
        simulate_chain(chain, make_shape("straight", 2.0), WaterModel(0.3), np.random.default_rng(0),
                       progress=False)


def test_the_interpolated_rays_match_exact_undistortion_to_a_ten_thousandth_of_a_pixel():
    from camchain.camera import rpi_v2_camera
    from render.scene import _rays

    for size in ((640, 480), (1640, 1232)):
        camera = rpi_v2_camera(size)
        rays = _rays(camera)
        rng = np.random.default_rng(0)
        u = np.r_[0, camera.width - 1, rng.integers(0, camera.width, 400)]
        v = np.r_[camera.height - 1, 0, rng.integers(0, camera.height, 400)]
        exact = camera.unproject(np.column_stack([u, v]).astype(float))[:, :2]
        assert np.abs(rays[v, u] - exact).max() * camera.fx < 1e-4

"""camchain.io.scene: the covariance ellipsoid is the covariance's own; links split by use."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from camchain.io.scene import covariance_ellipsoid, link_segments, links_markdown
from helpers import fake_scene_frame


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_the_ellipsoid_rebuilds_the_covariance(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(3, 3)) * rng.uniform(1e-3, 1.0)
    cov = a @ a.T + np.eye(3) * 1e-9
    half, quat_xyzw = covariance_ellipsoid(cov, sigmas=2.0)
    rotation = Rotation.from_quat(quat_xyzw).as_matrix()
    assert np.linalg.det(rotation) > 0
    rebuilt = rotation @ np.diag((half / 2.0) ** 2) @ rotation.T  # Σ = R diag(σᵢ²) Rᵀ
    assert np.allclose(rebuilt, cov, rtol=1e-6, atol=1e-12)


def test_links_are_drawn_between_placed_nodes_with_their_reason():
    frame = fake_scene_frame()
    segments = link_segments(frame)
    assert len(segments[True]) == frame.chain.node_count - 1
    (link, ends), = segments[False]
    assert (link["from"], link["to"]) == (0, 2)
    assert np.allclose(ends, [[0, 0, 0], [2, 0, 0]])
    assert "rejected: occluded" in links_markdown(frame)

"""The stable public API: every name the README promises imports from its package."""

from __future__ import annotations

import importlib
import inspect

import pytest

PROMISED = {
    "camchain": ["localise", "LocaliserConfig", "Localisation", "ChainSpec", "NodeSpec", "CameraModel", "Frame",
                 "load_dataset", "ChainEstimate", "CamchainError", "load_camera_model", "score_nodes"],
    "render": ["simulate_chain", "make_shape", "TetherShape", "WaterModel", "run_closed_loop"],
}


@pytest.mark.parametrize("package", ["camchain", "camchain.vision", "camchain.graph", "camchain.io", "camchain.flex",
                                     "render", "render.dynamics", "calib"])
def test_every_exported_name_resolves(package):
    module = importlib.import_module(package)
    assert module.__doc__ and len(module.__doc__) > 80, f"{package}'s __init__ documents its API"
    assert module.__all__, package
    for name in module.__all__:
        assert getattr(module, name) is not None, f"{package}.{name}"
    if package in PROMISED:
        assert set(PROMISED[package]) <= set(module.__all__)


def test_localise_is_the_function_not_a_module():
    import camchain
    import camchain.pipeline  # noqa: F401 - importing the module must not shadow the function

    assert inspect.isfunction(camchain.localise)
    from camchain import localise

    assert "frames" in inspect.signature(localise).parameters


def test_public_types_are_the_ones_the_pipeline_uses():
    import camchain
    import render
    from camchain.pipeline import LocaliserConfig
    from render.shapes import TetherShape

    assert camchain.LocaliserConfig is LocaliserConfig
    assert render.TetherShape is TetherShape
    shape = render.make_shape("arc", 3.0)
    assert isinstance(shape, render.TetherShape)
    chain = camchain.ChainSpec(length_m=3.0)
    assert isinstance(chain.nodes[0], camchain.NodeSpec)
    assert isinstance(chain.camera, camchain.CameraModel)

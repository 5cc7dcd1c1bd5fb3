"""Cross-check of render.dynamics.integrate against MoorDyn-C (the `moordyn` package, a test extra).

The same line in both: 10 m, 20 segments, 16 mm, 0.5 kg/m in fresh water, EA 1e5 N,
BA 5 N·s (MoorDyn applies it slack or taut, so ``slack_damping=True`` here), no
bending, Cdn 1.2, Cdt 0.008, Can 1, Cat 0, between a fixed point and a point 8 m away
at 10 m depth. Compared: the static shape (MoorDyn's initial-condition solve against
our model settled dynamically), then node positions while the free point moves on a
0.6 m × 0.4 m sinusoid of period 3 s for 6 s (MoorDyn RK2 at 0.2 ms; ours 2 ms).
Measured: static 0.03 mm, dynamic at most 2.9 mm (motions of up to 0.68 m).

No bending here: with EI > 0, MoorDyn 2.7.2's static shape of a 3 m line pinned 2 m
apart (EI = 2 and 10 N m²) sagged 15 and 28 mm less than both this model and an
independent elastica BVP (which agree to 0.7 mm, tests/render/test_dynamics.py), a
difference not investigated further; bending is validated against Euler–Bernoulli and
the elastica instead.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from render.dynamics.integrate import EndPath, build_model, simulate
from render.dynamics.params import Medium, ModelConfig, TetherParams

moordyn = pytest.importorskip("moordyn")

LENGTH, SPAN, SEGMENTS, DEPTH = 10.0, 8.0, 20, -10.0
LINE = TetherParams(
    diameter_m=0.016,
    mass_per_length_kg_m=0.5,
    axial_stiffness_n=1e5,
    axial_damping_n_s=5.0,
    bending_stiffness_n_m2=0.0,
    drag_normal=1.2,
    drag_tangential=0.008,
    added_mass_normal=1.0,
    added_mass_tangential=0.0,
    slack_damping=True,
)
AMPLITUDE = np.array([0.6, 0.0, 0.4])
PERIOD_S = 3.0


def _input_file() -> str:
    tp = LINE
    return f"""--------------------- MoorDyn Input File ------------------------------------
camchain cross-check
---------------------- LINE TYPES -----------------------------------------------------
TypeName Diam Mass/m EA BA/-zeta EI Cd Ca CdAx CaAx
(name) (m) (kg/m) (N) (N-s/-) (N-m^2) (-) (-) (-) (-)
tether {tp.diameter_m} {tp.mass_per_length_kg_m} {tp.axial_stiffness_n} {tp.axial_damping_n_s} 0 {tp.drag_normal} {tp.added_mass_normal} {tp.drag_tangential} {tp.added_mass_tangential}
---------------------- POINTS ---------------------------------------------------------
ID Attachment X Y Z Mass Volume CdA Ca
(#) (word/ID) (m) (m) (m) (kg) (m^3) (m^2) (-)
1 Fixed 0 0 {DEPTH} 0 0 0 0
2 Coupled {SPAN} 0 {DEPTH} 0 0 0 0
---------------------- LINES ----------------------------------------------------------
ID LineType AttachA AttachB UnstrLen NumSegs LineOutputs
(#) (name) (ID) (ID) (m) (-) (-)
1 tether 1 2 {LENGTH} {SEGMENTS} -
---------------------- OPTIONS --------------------------------------------------------
0 writeLog
2e-4 dtM
1000 WtrDnsty
9.80665 g
50 WtrDpth
0.5 dtIC
60 TmaxIC
1e-6 threshIC
------------------------- need this line ----------------------------------------------
"""


def _end(t: float) -> np.ndarray:
    return np.array([SPAN, 0.0, DEPTH]) + AMPLITUDE * math.sin(2 * math.pi * t / PERIOD_S)


def _end_velocity(t: float) -> np.ndarray:
    return AMPLITUDE * (2 * math.pi / PERIOD_S) * math.cos(2 * math.pi * t / PERIOD_S)


def test_same_line_as_moordyn_static_and_moving(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "line.txt").write_text(_input_file())
    system = moordyn.Create(str(tmp_path / "line.txt"))
    moordyn.SetVerbosity(system, moordyn.LEVEL_NONE)
    try:
        moordyn.Init(system, [SPAN, 0.0, DEPTH], [0.0, 0.0, 0.0])
        line = moordyn.GetLine(system, 1)

        def nodes() -> np.ndarray:
            return np.array([moordyn.GetLineNodePos(line, i) for i in range(SEGMENTS + 1)])

        md_static = nodes()
        md_moving = []
        t, dt = 0.0, 1e-3
        for k in range(1, 6001):
            moordyn.Step(system, list(_end(t)), list(_end_velocity(t)), t, dt)
            t = k * dt
            if k % 1000 == 0:
                md_moving.append(nodes())
    finally:
        moordyn.Close(system)

    # static: settle from a V of the right length
    model = build_model(LENGTH, SEGMENTS, ModelConfig(tether=LINE, medium=Medium.water(linear_damping_n_s_m2=2.0)))
    s = np.linspace(0.0, LENGTH, SEGMENTS + 1)
    half = LENGTH / 2
    sag = math.sqrt(half**2 - (SPAN / 2) ** 2)
    v_shape = np.column_stack([s * SPAN / LENGTH, 0 * s, DEPTH - sag * (1 - np.abs(s - half) / half)])
    static = simulate(model, v_shape, EndPath(lambda t: np.array([SPAN, 0.0, DEPTH])), 30.0, record_interval_s=5.0)
    assert md_static[:, 2].min() < DEPTH - 2.0  # it sags 2.66 m
    assert np.linalg.norm(static.positions_m[-1] - md_static, axis=1).max() < 0.5e-3

    # moving: same start (MoorDyn's static shape), same end motion, no extra damping
    model = build_model(LENGTH, SEGMENTS, ModelConfig(tether=LINE, medium=Medium.water()))
    moving = simulate(model, md_static, EndPath(_end), 6.0, record_interval_s=1.0, dt_s=2e-3)
    for k, md in enumerate(md_moving):
        ours = moving.positions_m[k + 1]
        displacement = np.linalg.norm(md - md_static, axis=1).max()
        difference = np.linalg.norm(ours - md, axis=1).max()
        assert difference < 5e-3, (k + 1, difference, displacement)
    assert max(np.linalg.norm(md - md_static, axis=1).max() for md in md_moving) > 0.5

"""Rough ground: the height-map surface against hand values and MuJoCo's own, a flat height field
against the plane, NPY maps relative to the config, and the [ground] / [condition_space] errors."""

import math

import mujoco
import numpy as np
import pytest

from rlv_mujoco.config import load_config, with_overrides
from rlv_mujoco.errors import ConfigError
from rlv_mujoco.landing import simulate
from rlv_mujoco.terrain import HeightMap, add_hfield_ground, generate_roughness, placed_height_map, surface_mesh

# A 3 x 3 map over [-2, 2]^2 (grid spacing 2 m): rows along y, columns along x.
HEIGHTS = np.array([[0.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]])


def test_height_on_the_triangulation_by_hand():
    hmap = HeightMap(HEIGHTS, 2.0, 2.0)
    # Grid nodes: (x, y) = (0, 0) is row 1, column 1; (2, 2) is row 2, column 2.
    assert hmap.height(0.0, 0.0) == pytest.approx(2.0)
    assert hmap.height(2.0, 2.0) == pytest.approx(1.0)
    assert hmap.height(-2.0, 2.0) == pytest.approx(0.0)
    # Cell [0, 2] x [0, 2], corners h(0,0) = 2, h(2,0) = 0, h(0,2) = 0, h(2,2) = 1, split along
    # (0,0)-(2,2). Below that diagonal (x > y) the plane through (0,0,2), (2,0,0), (2,2,1) is
    # z = 2 - x + y/2; above it, through (0,0,2), (0,2,0), (2,2,1), z = 2 + x/2 - y.
    assert hmap.height(1.5, 0.5) == pytest.approx(2 - 1.5 + 0.25)
    assert hmap.height(0.5, 1.5) == pytest.approx(2 + 0.25 - 1.5)
    assert hmap.height(1.0, 1.0) == pytest.approx(1.5)  # on the diagonal: the mean of 2 and 1
    # Vectorised, and clamped to the edge outside the map.
    xs = np.array([[1.5, 0.5], [9.0, -9.0]])
    ys = np.array([[0.5, 1.5], [9.0, -9.0]])
    np.testing.assert_allclose(hmap.height(xs, ys), [[0.75, 0.75], [1.0, 0.0]])


def test_height_matches_mujoco_surface():
    """A small sphere above a point: MuJoCo's distance = (height above the triangle's plane,
    along its normal) - radius, with the plane worked out by hand."""
    spec = mujoco.MjSpec()
    add_hfield_ground(spec, HeightMap(HEIGHTS, 2.0, 2.0), [1.0, 0.0, 0.0, 0.0])
    ball = spec.worldbody.add_body(name="ball", pos=[0, 0, 5])
    ball.add_freejoint()
    radius = 0.01
    ball.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0], contype=0, conaffinity=0)
    model = spec.compile()
    data = mujoco.MjData(model)
    # Plane z = 2 - x + y/2 below the diagonal: normal (1, -1/2, 1)/1.5.
    for x, y, above in [(1.5, 0.5, 0.05), (1.2, 0.3, 0.02), (1.8, 0.9, 0.1)]:
        z = 2 - x + y / 2 + above
        data.qpos[0:3] = [x, y, z]
        mujoco.mj_kinematics(model, data)
        dist = mujoco.mj_geomDistance(model, data, 1, 0, 0.5, None)
        assert dist == pytest.approx(above / 1.5 - radius, abs=1e-6)
        placed = placed_height_map(model, 0)
        assert placed.height_above(np.array([x, y, z])) == pytest.approx(above, abs=1e-9)


def test_surface_mesh_is_the_triangulated_surface():
    """The mesh drawn in recordings: its vertices are the grid nodes, and the plane of each
    triangle gives the surface height (by hand above, MuJoCo's) at points inside it."""
    hmap = HeightMap(HEIGHTS, 2.0, 2.0)
    vertices, normals, triangles = surface_mesh(hmap, np.eye(3))
    assert vertices.shape == (9, 3) and triangles.shape == (8, 3)
    np.testing.assert_allclose(vertices[4], [0.0, 0.0, 2.0])  # row 1, column 1
    np.testing.assert_allclose(vertices[8], [2.0, 2.0, 1.0])
    rng = np.random.default_rng(1)
    for tri in triangles:
        p = vertices[tri]
        for w in rng.dirichlet(np.ones(3), size=5):  # points inside the triangle
            x, y, z = w @ p
            assert hmap.height(x, y) == pytest.approx(z, abs=1e-12)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)
    # Turned: vertices and normals turn with the map frame.
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    turned, turned_normals, _ = surface_mesh(hmap, turn)
    np.testing.assert_allclose(turned, vertices @ turn.T)
    np.testing.assert_allclose(turned_normals, normals @ turn.T)


def test_generated_roughness_seeded_and_scaled():
    a = generate_roughness(0.05, 1.5, size=(3.0, 2.0), resolution=0.1, seed=7)
    b = generate_roughness(0.05, 1.5, size=(3.0, 2.0), resolution=0.1, seed=7)
    c = generate_roughness(0.05, 1.5, size=(3.0, 2.0), resolution=0.1, seed=8)
    assert a.shape == (41, 61)
    np.testing.assert_array_equal(a.heights, b.heights)
    assert not np.allclose(a.heights, c.heights)
    assert np.abs(a.heights).max() == pytest.approx(0.05)
    assert abs(a.heights.mean()) < 1e-12
    assert np.all(generate_roughness(0.0, 1.5, size=(1.0, 1.0)).heights == 0.0)


@pytest.fixture(scope="module")
def flat_hfield(reference_cfg):
    # 0.1 m cells: finer than the pad (radius 0.15), where a large distmax would go wrong.
    return with_overrides(reference_cfg, {"ground": {"kind": "hfield", "size": [6.0, 6.0], "resolution": 0.1}})


@pytest.mark.parametrize("condition", ["cond1", "cond2"])
def test_flat_height_field_matches_plane(reference_cfg, flat_hfield, condition):
    plane = simulate(reference_cfg, condition, duration=0.3)
    field = simulate(flat_hfield, condition, duration=0.3)
    for key in ("a_max", "f_max", "s_max", "c_min"):
        assert getattr(field, key) == pytest.approx(getattr(plane, key), rel=0.01), key
    for leg_plane, leg_field in zip(plane.legs, field.legs):
        assert leg_field["f_max"] == pytest.approx(leg_plane["f_max"], rel=0.01)
    # The same pad force at the same instant (cond2 is on a 2 deg slope: the map is tilted).
    np.testing.assert_allclose(
        field.trajectory.contact_force, plane.trajectory.contact_force, rtol=0, atol=0.01 * np.abs(plane.trajectory.contact_force).max()
    )


def test_npy_map_relative_to_config(tmp_path, reference_path, reference_cfg):
    level = 0.3
    np.save(tmp_path / "heights.npy", np.full((31, 31), level))
    text = reference_path.read_text() + '\n[ground]\nkind = "hfield"\nfile = "heights.npy"\nsize = [6.0, 6.0]\n'
    (tmp_path / "raised.toml").write_text(text)
    cfg = load_config(tmp_path / "raised.toml")
    assert cfg.ground.file == str((tmp_path / "heights.npy").resolve())
    raised = simulate(cfg, "cond1", duration=0.3)
    plane = simulate(reference_cfg, "cond1", duration=0.3)
    # Ground raised by 0.3 m everywhere: the same landing, clearance above the new ground.
    assert raised.c_min == pytest.approx(plane.c_min, rel=0.01)
    assert raised.f_max == pytest.approx(plane.f_max, rel=0.01)
    start = raised.trajectory.qpos[0, 2] - plane.trajectory.qpos[0, 2]
    assert start == pytest.approx(level, abs=1e-6)


def test_rough_ground_unequal_legs(reference_cfg):
    rough = with_overrides(
        reference_cfg,
        {"ground": {"kind": "hfield", "size": [6.0, 6.0], "resolution": 0.1, "amplitude": 0.05, "wavelength": 1.5, "seed": 3}},
    )
    result = simulate(rough, "cond1", duration=0.3)
    forces = [leg["f_max"] for leg in result.legs]
    assert max(forces) / min(forces) > 1.01  # the symmetric touchdown is no longer symmetric
    # The lowest pad starts just touching the terrain.
    assert result.trajectory.pad_distance[0].min() == pytest.approx(0.0, abs=1e-4)
    assert result.stable


@pytest.mark.parametrize(
    "ground, message",
    [
        ({"kind": "rock"}, "ground.kind"),
        ({"kind": "plane", "amplitude": 0.1}, "ground.amplitude"),
        ({"kind": "hfield", "file": "/nonexistent/heights.npy"}, "ground.file"),
        ({"kind": "hfield", "amplitude": -0.1}, "ground.amplitude"),
        ({"kind": "hfield", "size": [5.0]}, "ground.size"),
        ({"kind": "hfield", "seed": 1.5}, "ground.seed"),
        ({"kind": "hfield", "colour": "red"}, "ground.colour"),
        ({"kind": "hfield", "resolution": 0.001}, "ground.resolution"),
    ],
)
def test_bad_ground_named(reference_cfg, ground, message):
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        with_overrides(reference_cfg, {"ground": ground})


def test_npy_map_malformed(tmp_path, reference_cfg):
    np.save(tmp_path / "flat.npy", np.zeros(10))
    cfg = with_overrides(reference_cfg, {"ground": {"kind": "hfield", "file": str(tmp_path / "flat.npy")}})
    with pytest.raises(ConfigError, match="ground.file"):
        simulate(cfg, "cond1", duration=0.01)


@pytest.mark.parametrize(
    "space, message",
    [
        ({"v_horizontal": [0.0, 1.0]}, "condition_space.v_vertical: missing"),
        ({"v_vertical": [3.5, 2.0]}, "condition_space.v_vertical: low must be <= high"),
        ({"v_vertical": [2.0]}, "condition_space.v_vertical: expected"),
        ({"v_vertical": [2.0, 3.0], "slope_deg": [0.0, 50.0]}, "condition_space.slope_deg"),
        ({"v_vertical": [2.0, 3.0], "friction_scale": [-1.0, 1.0]}, "condition_space.friction_scale"),
        ({"v_vertical": [2.0, 3.0], "gust": [0.0, 1.0]}, "condition_space.gust: unknown key"),
        ({"v_vertical": [2.0, 3.0], "duration": 0.0}, "condition_space.duration"),
    ],
)
def test_bad_condition_space_named(reference_cfg, space, message):
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        with_overrides(reference_cfg, {"condition_space": space})


def test_condition_space_defaults(reference_cfg):
    cfg = with_overrides(reference_cfg, {"condition_space": {"v_vertical": [2.0, 3.0]}})
    space = cfg.condition_space
    assert space.varied == ("v_vertical",)
    assert space.bounds["friction_scale"] == (1.0, 1.0)
    assert space.bounds["slope_deg"] == (0.0, 0.0)
    assert space.duration == 1.0
    assert math.isclose(space.bounds["v_vertical"][1], 3.0)

"""The procedural vehicle models: closed and oriented, standardised, symmetric, annotated."""

from __future__ import annotations

import numpy as np
import pytest

from vehicles.meshes import (
    FAMILIES,
    KEYPOINT_MIRROR,
    KEYPOINT_NAMES,
    PARTS,
    ModelSettings,
    edge_report,
    make_models,
    mirror_model,
    plane_deviation,
    point_triangle_distance,
    signed_volume,
    standardised,
)
from vehicles.meshes.topology import connected_components, face_areas


@pytest.fixture(scope="module")
def models():
    return make_models(ModelSettings(per_family=2, seed=3))


def test_edge_report_finds_holes_flips_and_accepts_a_tetrahedron():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    f = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    assert edge_report(f).closed_and_oriented
    assert signed_volume(v, f) == pytest.approx(1 / 6)
    hole = edge_report(f[1:])
    assert hole.boundary == 3 and not hole.closed_and_oriented
    flipped = f.copy()
    flipped[0] = flipped[0, ::-1]
    report = edge_report(flipped)
    assert report.misoriented == 3 and report.boundary == 0
    doubled = edge_report(np.concatenate([f, f[:1]]))
    assert doubled.non_manifold == 3


def test_point_triangle_distance_by_hand():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    f = np.array([[0, 1, 2]])
    pts = np.array([[0.2, 0.2, 2.0], [2.0, 0.0, 0.0], [-1.0, -1.0, 0.0], [1.0, 1.0, 0.0]])
    assert point_triangle_distance(pts, v, f) == pytest.approx(
        [2.0, 1.0, np.sqrt(2), np.sqrt(0.5)])


def test_every_model_is_closed_and_outward_component_by_component(models):
    for m in models:
        assert edge_report(m.faces).closed_and_oriented, m.model_id
        labels = connected_components(len(m.vertices), m.faces)
        assert len(np.unique(labels)) == 9  # body, 4 wheels, 4 lamps
        for c in np.unique(labels):
            assert signed_volume(m.vertices, m.faces[labels == c]) > 0, (m.model_id, c)


def test_models_are_standardised_metric_and_face_plus_x(models):
    for m in models:
        lo, hi = m.vertices.min(axis=0), m.vertices.max(axis=0)
        assert (lo[:2] + hi[:2]) == pytest.approx([0, 0], abs=1e-9)
        assert lo[2] == pytest.approx(0.0, abs=1e-12)
        kp = dict(zip(KEYPOINT_NAMES, m.keypoints, strict=True))
        assert kp["left_front_light"][0] > kp["left_back_trunk"][0]
        assert kp["left_front_wheel"][0] > kp["left_back_wheel"][0]
        assert kp["left_front_wheel"][1] > 0  # y is the vehicle's left
        head = m.vertices[m.faces[m.face_part == PARTS.index("head_light")]]
        assert head[..., 0].max() == pytest.approx(hi[0])
        assert kp["left_front_wheel"][2] == pytest.approx(m.params["wheel_radius"])
        low, high = {"sedan": (4.0, 5.0), "suv": (4.3, 5.0), "cargo": (4.9, 7.3)}[m.family]
        assert low < m.extent[0] < high
        vertices, keypoints = standardised(m)
        extent = vertices.max(axis=0) - vertices.min(axis=0)
        assert extent.max() == pytest.approx(6.0, abs=1e-6)
        assert (vertices.max(axis=0) + vertices.min(axis=0)) == pytest.approx(np.zeros(3),
                                                                              abs=1e-9)


def test_families_differ_in_size(models):
    by = {f: [m for m in models if m.family == f] for f in FAMILIES}
    assert max(m.extent[2] for m in by["sedan"]) < min(m.extent[2] for m in by["suv"])
    assert max(m.extent[2] for m in by["suv"]) < min(m.extent[2] for m in by["cargo"])


def test_several_thousand_triangles_of_uneven_sizes(models):
    for m in models:
        assert 5000 < m.n_triangles < 20000
        areas = face_areas(m.vertices, m.faces)
        assert areas.min() > 0
        assert areas.max() / areas.min() > 100
        # the 1000 widest triangles are a real choice: they cover far from all of the surface
        top = np.sort(areas)[::-1][:1000].sum() / areas.sum()
        assert 0.35 < top < 0.95


def test_keypoints_lie_on_the_surface(models):
    for m in models:
        d = point_triangle_distance(m.keypoints, m.vertices, m.faces)
        assert d.max() < 1e-6, (m.model_id, KEYPOINT_NAMES[int(np.argmax(d))])


@pytest.mark.slow
def test_left_right_mirror_symmetry(models):
    for m in models:
        mirrored, mirrored_kp = mirror_model(m)
        np.testing.assert_allclose(mirrored_kp, m.keypoints, atol=1e-12)
        # the mirror image of every triangle is a triangle of the mesh
        def triangle_set(corners):
            return {tuple(sorted(map(tuple, t))) for t in np.round(corners, 9)}

        assert triangle_set(m.triangles()) == triangle_set(mirrored[m.faces]), m.model_id
    assert [KEYPOINT_NAMES[i] for i in KEYPOINT_MIRROR[:2]] == ["right_front_wheel",
                                                                "left_front_wheel"]


def test_side_and_roof_faces_are_planar_where_the_keypoints_say(models):
    for m in models:
        for plane in ("left", "right", "roof", "front", "back"):
            assert plane_deviation(m, plane) < 1e-9, (m.model_id, plane)
        left = m.plane_points("left")
        assert left[:, 1] == pytest.approx(np.full(6, m.extent[1] / 2))
        roof = m.plane_points("roof")
        assert roof[:, 2] == pytest.approx(np.full(4, roof[0, 2])) or m.family == "cargo"


def test_same_settings_same_models_and_parts_present(models):
    again = make_models(ModelSettings(per_family=2, seed=3))
    for a, b in zip(models, again, strict=True):
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
        assert np.array_equal(a.face_part, b.face_part)
    other = make_models(ModelSettings(per_family=2, seed=4))
    assert not np.array_equal(models[0].vertices, other[0].vertices)
    for m in models:
        present = set(np.unique(m.face_part))
        assert {PARTS.index(p) for p in ("body", "window", "tire", "rim", "head_light",
                                         "tail_light")} <= present
        assert (PARTS.index("stripe") in present) == m.textured

import numpy as np
import pytest

from sitl.model.dynamics import plant_row
from sitl.model.linear import (
    TEXT_TYPOS,
    compare_with_paper,
    hover_jacobian,
    paper_matrices,
    paper_matrices_ned,
    printed_b50_sign_note,
    ranks,
)


@pytest.fixture
def vehicle(default_config):
    return default_config.vehicle


@pytest.fixture
def p(default_config):
    """The printed model's plant: no drag (at hover the quadratic drag has no Jacobian, but a finite
    difference leaves a trace of it)."""
    from dataclasses import replace

    c = default_config
    return plant_row(replace(c.vehicle, drag_area_m2=0.0), c.actuators, c.noise)


def test_printed_matrices_verbatim(vehicle):
    lm = paper_matrices(vehicle)
    expected_a = {(0, 1): 1, (2, 3): 1, (4, 5): 1, (6, 7): 1, (8, 9): 1, (10, 11): 1, (1, 8): -9.81, (3, 6): 9.81}
    expected_b = {(5, 0): 1 / 0.725, (7, 1): 0.225 / 0.116e-3, (9, 2): 0.042 / 0.0408e-3, (11, 3): 0.225 / 0.105e-3}
    for matrix, expected in ((lm.A, expected_a), (lm.B, expected_b)):
        assert np.count_nonzero(matrix) == len(expected)
        for (r, c), value in expected.items():
            assert matrix[r, c] == pytest.approx(value)
    assert np.array_equal(lm.C, np.eye(12)) and not lm.D.any()


def test_ranks_are_full(vehicle, p):
    assert ranks(paper_matrices(vehicle)) == (12, 12)
    assert ranks(hover_jacobian(p)) == (12, 12)


def test_jacobian_agrees_with_the_printed_model_except_the_named_entries(vehicle, p):
    differences = compare_with_paper(vehicle, p)
    assert [(d.matrix, d.row, d.col) for d in differences] == [("B", 1, 2)]
    only = differences[0]
    assert only.printed == 0.0 and only.jacobian == pytest.approx(-1 / 0.725)
    assert "u3" in only.explanation


def test_printed_b50_is_z_up_against_the_texts_z_down(vehicle, p):
    printed = paper_matrices(vehicle).B[5, 0]
    jac = hover_jacobian(p).B[5, 0]
    assert printed == pytest.approx(1 / 0.725)
    assert jac == pytest.approx(-1 / 0.725)
    assert paper_matrices_ned(vehicle).B[5, 0] == pytest.approx(jac)
    assert "z-up" in printed_b50_sign_note(vehicle)


def test_psi_dot_typo_is_named_and_the_printed_a_is_right(vehicle, p):
    assert any("x11" in note and "x12" in note for note in TEXT_TYPOS)
    A = paper_matrices(vehicle).A
    assert A[10, 11] == 1 and A[10, 10] == 0
    assert hover_jacobian(p).A[10, 11] == pytest.approx(1.0)

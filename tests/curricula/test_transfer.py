import numpy as np
import pytest

from curricula.transfer import transfer_q


def test_only_values_above_threshold_are_carried_and_attenuated():
    src = np.array([[10.0, 7.0, 5.0, -3.0]])
    out = transfer_q(src, np.array([0]), np.zeros((1, 4)))
    # 60 % of 10 is 6: 10 and 7 are carried at 60 %, 5 and -3 are not.
    assert out.tolist() == [[6.0, pytest.approx(4.2), 0.0, 0.0]]


def test_nothing_is_carried_when_the_best_value_is_zero_or_negative():
    src = np.array([[0.0, 0.0, -1.0, -2.0], [-5.0, -6.0, -7.0, -8.0]])
    init = np.full((2, 4), 0.5)
    out = transfer_q(src, np.array([0, 1]), init)
    assert np.array_equal(out, init)


def test_mapping_selects_the_source_state():
    src = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 2.0]])
    out = transfer_q(src, np.array([1, 1, 0]), np.zeros((3, 4)))
    assert out[:, 3].tolist() == [pytest.approx(1.2), pytest.approx(1.2), 0.0]
    assert out[2, 0] == pytest.approx(0.6)


def test_threshold_and_attenuation_are_parameters():
    src = np.array([[10.0, 9.0, 1.0, 0.0]])
    out = transfer_q(src, np.array([0]), np.zeros((1, 4)), threshold=0.95, attenuation=0.5)
    assert out.tolist() == [[5.0, 0.0, 0.0, 0.0]]


def test_shape_mismatch_is_refused():
    with pytest.raises(ValueError, match="mapping"):
        transfer_q(np.zeros((2, 4)), np.array([0]), np.zeros((2, 4)))

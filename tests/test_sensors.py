import numpy as np

from sitl.model.sensors import rng_states, sample_normal


def test_same_seed_same_numbers_and_different_seeds_differ():
    std = np.ones(12)
    a, b, c = rng_states([7]), rng_states([7]), rng_states([8])
    draws_a = [sample_normal(a, std) for _ in range(3)]
    draws_b = [sample_normal(b, std) for _ in range(3)]
    assert all(np.array_equal(x, y) for x, y in zip(draws_a, draws_b, strict=True))
    assert not np.array_equal(draws_a[0], sample_normal(c, std))


def test_draws_have_the_requested_spread():
    std = np.array([0.02, 0.05, 0.0, 1.0] * 3)
    state = rng_states([3])
    draws = np.array([sample_normal(state, std) for _ in range(20000)])
    assert np.allclose(draws.std(axis=0), std, rtol=0.03)
    assert np.all(np.abs(draws.mean(axis=0)) < 4 * std / np.sqrt(20000) + 1e-12)
    assert np.all(draws[:, std == 0] == 0)

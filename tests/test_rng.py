"""The run's generator: seeded, reproducible, snapshots for the REPL's :p, reseeding in place."""

import pytest

from dnpl.rng import MAX_SEED, Rng


def test_same_seed_same_draws_across_blocks():
    a, b = Rng(11), Rng(11)
    assert [a.normal() for _ in range(1500)] == [b.normal() for _ in range(1500)]  # > two 512-blocks
    assert [Rng(11).normal() for _ in range(3)] != [Rng(12).normal() for _ in range(3)]


def test_snapshot_restore_repeats_the_following_draws():
    r = Rng(5)
    [r.normal() for _ in range(100)]
    snap = r.snapshot()
    first = [r.normal() for _ in range(700)] + [r.uniform()]
    r.restore(snap)
    assert [r.normal() for _ in range(700)] + [r.uniform()] == first


def test_reseed_in_place_keeps_bound_methods_working():
    r = Rng(1)
    normal = r.normal  # compiled code holds this
    [normal() for _ in range(10)]
    r.reseed(9)
    assert normal() == Rng(9).normal()


def test_standard_normal_moments():
    r = Rng(2024)
    xs = [r.normal() for _ in range(20000)]
    mean = sum(xs) / len(xs)
    var = sum((x - mean) ** 2 for x in xs) / (len(xs) - 1)
    # 4 standard errors: SE(mean) = 1/sqrt(N), SE(var) ≈ sqrt(2/N)
    assert abs(mean) < 4 / len(xs) ** 0.5
    assert abs(var - 1) < 4 * (2 / len(xs)) ** 0.5


@pytest.mark.parametrize("seed", [-1, MAX_SEED + 1])
def test_seed_range(seed):
    with pytest.raises(ValueError):
        Rng(seed)

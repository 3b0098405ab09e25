"""benchmarks.stats: Welch's interval and p against scipy and a textbook case, the seeded bootstrap,
the interval of a mean, and the wording of a claim."""

import doctest
import math

import numpy as np
import pytest
from scipy import stats as scipy_stats

import benchmarks.stats
from benchmarks.stats import bootstrap_diff, claim, mean_ci, shown, welch


def test_welch_matches_scipy_ttest_ind():
    rng = np.random.default_rng(3)
    a, b = rng.normal(1.0, 1.0, 7), rng.normal(0.0, 3.0, 12)
    d = welch(a, b, level=0.9)
    ref = scipy_stats.ttest_ind(a, b, equal_var=False)
    ci = ref.confidence_interval(0.9)
    assert d.diff == pytest.approx(a.mean() - b.mean(), rel=1e-12)
    assert d.p == pytest.approx(ref.pvalue, rel=1e-10)
    assert (d.lo, d.hi) == pytest.approx((ci.low, ci.high), rel=1e-10)
    assert (d.n_a, d.n_b, d.method, d.level) == (7, 12, "welch", 0.9)


def test_welch_textbook_values():
    # a - b = 2; var/n = 1/3 each; se = sqrt(2/3); df = (2/3)^2 / (2 * (1/3)^2 / 2) = 4
    d = welch([3.0, 4.0, 5.0], [1.0, 2.0, 3.0])
    half = 2.776445 * math.sqrt(2 / 3)          # t(0.975, 4)
    assert (d.lo, d.hi) == pytest.approx((2 - half, 2 + half), rel=1e-6)
    assert d.p == pytest.approx(2 * scipy_stats.t.sf(2 / math.sqrt(2 / 3), 4), rel=1e-12)
    assert not d.excludes_zero


def test_welch_without_spread_and_nans_dropped():
    d = welch([2.0, 2.0, float("nan")], [1.0, 1.0, None])
    assert (d.diff, d.lo, d.hi, d.p, d.n_a) == (1.0, 1.0, 1.0, 0.0, 2)


@pytest.mark.parametrize("call, field", [
    (lambda: welch([1.0], [1.0, 2.0]), "a needs at least 2"),
    (lambda: welch([1.0, 2.0], [1.0, 2.0], level=1.5), "level must be in"),
    (lambda: bootstrap_diff([1.0, 2.0], [1.0], paired=True), "paired needs len"),
    (lambda: bootstrap_diff([1.0, 2.0], [1.0, 3.0], n=10), "n must be an integer"),
    (lambda: mean_ci([1.0, 2.0], level=0), "level must be in"),
])
def test_bad_input_names_the_field(call, field):
    with pytest.raises(ValueError, match=field):
        call()


def test_bootstrap_is_seeded_and_close_to_welch_on_large_samples():
    rng = np.random.default_rng(0)
    a, b = rng.normal(1.0, 1.0, 400), rng.normal(0.5, 1.0, 400)
    one, two = bootstrap_diff(a, b, rng_seed=5), bootstrap_diff(a, b, rng_seed=5)
    assert one == two and bootstrap_diff(a, b, rng_seed=6) != one
    w = welch(a, b)
    assert one.diff == pytest.approx(w.diff, rel=1e-12)
    assert (one.lo, one.hi) == pytest.approx((w.lo, w.hi), abs=0.02)
    assert one.method == "bootstrap" and one.p < 0.01 and one.excludes_zero


def test_bootstrap_percentiles_match_scipy():
    rng = np.random.default_rng(1)
    a, b = rng.exponential(2.0, 30), rng.exponential(1.0, 25)
    mine = bootstrap_diff(a, b, n=20000)
    ref = scipy_stats.bootstrap((a, b), lambda x, y, axis: x.mean(axis) - y.mean(axis), n_resamples=20000,
                                method="percentile", vectorized=True, rng=np.random.default_rng(1))
    ci = ref.confidence_interval
    assert (mine.lo, mine.hi) == pytest.approx((ci.low, ci.high), abs=0.1)


def test_paired_bootstrap_removes_the_shared_part():
    rng = np.random.default_rng(2)
    shared = rng.normal(0.0, 10.0, 50)                # per-episode difficulty, common to both
    a, b = shared + 1.0 + rng.normal(0, 0.1, 50), shared + rng.normal(0, 0.1, 50)
    assert not welch(a, b).excludes_zero             # unpaired, the shared spread hides 1.0
    p = bootstrap_diff(a, b, paired=True)
    assert p.method == "paired bootstrap" and p.lo > 0.9 and p.hi < 1.1


def test_mean_ci_student_t():
    iv = mean_ci([1.0, 2.0, 3.0, float("nan")])
    assert (iv.mean, iv.n) == (2.0, 3)
    assert iv.hi - 2.0 == pytest.approx(4.302653 / math.sqrt(3), rel=1e-6)  # t(0.975, 2) sd/sqrt(n)
    assert math.isnan(mean_ci([5.0]).lo) and mean_ci([]).n == 0


def test_claim_wording():
    up = welch([5.0, 6.0, 7.0], [1.0, 2.0, 3.0])
    assert claim(up, "A beats B") == "A beats B (difference 4, 95 % interval [1.73, 6.27], Welch p = 0.008)"
    flat = welch([3.0, 4.0, 5.0], [1.0, 2.0, 3.0])
    assert claim(flat, "A beats B", unit="s").startswith("not shown: A beats B (difference 2 s, "
                                                         "95 % interval [")
    # steps to reach a level: lower is better, so a negative interval shows "faster"
    down = welch([1.0, 2.0, 3.0], [5.0, 6.0, 7.0])
    assert shown(down, higher_is_better=False) and not shown(down)
    assert claim(down, "A is faster", higher_is_better=False).startswith("A is faster (difference -4")
    assert claim(flat, "A is faster", higher_is_better=False).startswith("not shown: A is faster (")


def test_claim_says_when_the_opposite_is_shown():
    up, down = welch([5.0, 6.0, 7.0], [1.0, 2.0, 3.0]), welch([1.0, 2.0, 3.0], [5.0, 6.0, 7.0])
    text = "(difference -4, 95 % interval [-6.27, -1.73], Welch p = 0.008)"
    assert claim(down, "A beats B") == f"the opposite is shown, not that A beats B {text}"
    assert claim(down, "A beats B", opposite="B beats A") == f"B beats A {text}"
    # lower is better (steps to reach a level): a positive interval shows "slower"
    assert claim(up, "A is faster", higher_is_better=False).startswith(
        "the opposite is shown, not that A is faster (difference 4, ")
    slower = claim(up, "A is faster", higher_is_better=False, opposite="A is slower")
    assert slower.startswith("A is slower (difference 4, ")
    # the opposite sentence is used only where the opposite is shown
    assert claim(up, "A beats B", opposite="B beats A").startswith("A beats B (difference 4")
    flat = welch([3.0, 4.0, 5.0], [1.0, 2.0, 3.0])
    assert claim(flat, "A beats B", opposite="B beats A").startswith("not shown: A beats B (")


def test_large_numbers_are_written_without_an_exponent():
    d = welch([500_000.0, 650_000.0, 600_000.0], [700_000.0, 1_000_000.0, 850_000.0])
    text = claim(d, "A is faster", unit="env steps", higher_is_better=False)
    assert "difference -267,000 env steps" in text and "e+" not in text


def test_doctests():
    failed, attempted = doctest.testmod(benchmarks.stats)
    assert failed == 0 and attempted > 0

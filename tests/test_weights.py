import pytest
import torch as th

from sb3_rlad.rlad.weights import WEIGHT_FUNCTIONS, ScoreWeighting, weight_statistics

MEDIAN, SPREAD = 2.5, 0.8
# Weight functions with the calibrations under which f is finite and positive at the training median
VALID_COMBINATIONS = [
    ("inverse", "ratio"),
    ("sigmoid", "ratio"),
    ("sigmoid", "zscore"),
    ("exp", "ratio"),
    ("exp", "zscore"),
    ("none", "ratio"),
    ("none", "zscore"),
]


def sorted_scores() -> th.Tensor:
    """Scores from far below 0 to far above the median, increasing, including 0 and the median."""
    return th.cat([th.linspace(-20.0, 40.0, 1001), th.tensor([0.0, MEDIAN])]).sort().values


@pytest.mark.parametrize("weight_fn, calibration", VALID_COMBINATIONS)
@pytest.mark.parametrize("w_max", [1.0, 3.0, None])
def test_weights_non_negative_non_increasing_bounded(weight_fn: str, calibration: str, w_max: float | None) -> None:
    weighting = ScoreWeighting(weight_fn, calibration, median=MEDIAN, spread=SPREAD, w_max=w_max)  # type: ignore[arg-type]
    weights = weighting(sorted_scores())
    assert th.isfinite(weights).all()
    assert (weights >= 0).all()
    assert (weights[1:] <= weights[:-1] + 1e-6).all()
    if w_max is not None:
        assert weights.max() <= w_max
    if weight_fn != "none":
        assert weights[-1] < weights[0], "an atypical score must weigh less than a typical one"


@pytest.mark.parametrize("weight_fn, calibration", VALID_COMBINATIONS)
def test_calibration_gives_the_median_weight_one(weight_fn: str, calibration: str) -> None:
    weighting = ScoreWeighting(weight_fn, calibration, median=MEDIAN, spread=SPREAD, w_max=None)  # type: ignore[arg-type]
    assert weighting(th.tensor([MEDIAN])).item() == pytest.approx(1.0, abs=1e-6)


def test_design_formulas() -> None:
    scores = th.tensor([0.5, 2.5, 5.0, 10.0])
    inverse = ScoreWeighting("inverse", "ratio", median=MEDIAN, w_max=1.0)(scores)
    assert th.allclose(inverse, th.clamp(MEDIAN / scores, max=1.0))
    sigmoid = ScoreWeighting("sigmoid", "zscore", median=MEDIAN, spread=SPREAD, w_max=1.0)(scores)
    assert th.allclose(sigmoid, th.clamp(2 * th.sigmoid(-(scores - MEDIAN) / SPREAD), max=1.0))
    exp = ScoreWeighting("exp", "ratio", median=MEDIAN, w_max=None, temperature=2.0)(scores)
    assert th.allclose(exp, th.exp(-(scores / MEDIAN - 1) / 2.0))


def test_uncalibrated_weights_are_the_papers_raw_functions() -> None:
    scores = th.tensor([0.25, 1.0, 4.0])
    assert th.allclose(ScoreWeighting("inverse", "none", w_max=None)(scores), 1 / scores)
    assert th.allclose(ScoreWeighting("sigmoid", "none", w_max=None)(scores), th.sigmoid(-scores))


def test_inverse_weight_of_a_zero_score_is_bounded() -> None:
    weights = ScoreWeighting("inverse", "ratio", median=1.0, w_max=None)(th.tensor([0.0, -1.0]))
    assert th.isfinite(weights).all()
    assert ScoreWeighting("inverse", "ratio", median=1.0, w_max=5.0)(th.tensor([0.0])).item() == 5.0


def test_callable_weight_function() -> None:
    weighting = ScoreWeighting(lambda x: 1 / (1 + x.square()), "zscore", median=MEDIAN, spread=SPREAD, w_max=None)
    assert weighting(th.tensor([MEDIAN])).item() == pytest.approx(1.0)
    assert weighting(th.tensor([MEDIAN + SPREAD])).item() == pytest.approx(0.5)


def test_batch_normalization_gives_mean_one() -> None:
    weights = ScoreWeighting("inverse", "ratio", median=MEDIAN, w_max=None, normalize_batch=True)(th.tensor([1.0, 2.0, 8.0]))
    assert weights.mean().item() == pytest.approx(1.0)


def test_weights_are_detached() -> None:
    scores = th.tensor([1.0, 3.0], requires_grad=True)
    assert not ScoreWeighting("inverse", "ratio", median=MEDIAN)(scores).requires_grad


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"weight_fn": "cubic"}, "Unknown weight function"),
        ({"weight_fn": "inverse", "calibration": "zscore"}, "non-negative scores"),
        ({"weight_fn": lambda x: x.clamp_min(0.0), "calibration": "zscore"}, "positive and finite"),
        ({"calibration": "ratio", "median": -1.0}, "positive training median"),
        ({"calibration": "zscore", "weight_fn": "sigmoid", "spread": 0.0}, "positive training score spread"),
        ({"calibration": "minmax"}, "Unknown calibration"),
        ({"w_max": 0.0}, "w_max"),
        ({"weight_fn": "exp", "temperature": 0.0}, "temperature"),
    ],
)
def test_invalid_weightings_are_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ScoreWeighting(**kwargs)


def test_registry_names() -> None:
    assert set(WEIGHT_FUNCTIONS) == {"inverse", "sigmoid", "exp", "none"}


def test_weight_statistics() -> None:
    weights = th.linspace(0.0, 1.0, 11)
    stats = weight_statistics(weights)
    assert {key: round(value.item(), 4) for key, value in stats.items()} == {
        "weight_mean": 0.5,
        "weight_min": 0.0,
        "weight_p10": 0.1,
        "weight_p90": 0.9,
        "weight_frac_below_half": round(5 / 11, 4),
    }
    assert all(value.ndim == 0 for value in stats.values())


@pytest.mark.parametrize("n", [1, 2, 7, 256])
def test_weight_percentiles_interpolate_like_torch_quantile(n: int) -> None:
    weights = th.rand(n, generator=th.Generator().manual_seed(n))
    stats = weight_statistics(weights)
    expected = th.quantile(weights, th.tensor([0.1, 0.9]))
    th.testing.assert_close(th.stack([stats["weight_p10"], stats["weight_p90"]]), expected)

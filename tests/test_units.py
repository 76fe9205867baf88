"""Units: forecasts come back in the units of X, with the body-weight normalization inside."""

import numpy as np
import pandas as pd
import pytest
import torch

from sklearn_gmoe.channels import WRENCHES
from sklearn_gmoe.preprocessing import BodyWeightNormalizer


def test_forecast_is_in_the_units_of_x(recording, small):
    # Standardization makes the network blind to a channel's scale: scaling a target channel
    # by 10 and shifting it must scale and shift its forecast the same way, and nothing else.
    X, y = recording
    base = small("gmoe").fit(X, y).predict(X)
    X2 = X.copy()
    X2["l_shoe_fz"] = 10 * X2["l_shoe_fz"] + 3.0
    scaled = small("gmoe").fit(X2, y).predict(X2)
    j = small.targets.index("l_shoe_fz")
    np.testing.assert_allclose(scaled[..., j], 10 * base[..., j] + 3.0, rtol=1e-4, atol=1e-3)
    others = [i for i in range(len(small.targets)) if i != j]
    np.testing.assert_allclose(scaled[..., others], base[..., others], rtol=1e-4, atol=1e-5)


def test_body_mass_normalizes_inside_and_forecasts_in_newtons(recording, small):
    X, y = recording
    inside = small("gmoe", body_mass=70.0).fit(X, y)
    weight = 70.0 * 9.81
    normalized = BodyWeightNormalizer(mass=70.0).fit_transform(X)
    outside = small("gmoe").fit(normalized, y)  # the same network, on wrenches per body weight
    wrench = np.isin(small.targets, WRENCHES)
    forecast, per_weight = inside.predict(X), outside.predict(normalized)
    np.testing.assert_allclose(forecast[..., wrench], per_weight[..., wrench] * weight, rtol=1e-12)
    np.testing.assert_array_equal(forecast[..., ~wrench], per_weight[..., ~wrench])
    # the same metrics, to the rounding of the forecasts' conversion (as the forecasts above)
    assert inside.evaluate(X, y) == pytest.approx(outside.evaluate(normalized, y), rel=1e-12)


def test_a_body_mass_channel_serves_several_subjects(recording, small):
    X, y = recording
    # Subject B is subject A, 20 % heavier: the same motion, shoe wrenches 20 % larger.
    a = X.assign(body_mass=70.0)
    b = a.assign(body_mass=84.0)
    b[list(WRENCHES)] *= 1.2
    both = pd.concat([a, b], ignore_index=True)
    labels = pd.concat([y, y], ignore_index=True)
    est = small("gmoe", body_mass="body_mass").fit(both, labels, groups=np.repeat([0, 1], len(X)))
    assert "body_mass" not in est.target_names_
    wrench = np.isin(small.targets, WRENCHES)
    on_a, on_b = est.predict(a), est.predict(b)
    np.testing.assert_allclose(on_b[..., wrench], 1.2 * on_a[..., wrench], rtol=1e-9)
    np.testing.assert_allclose(on_b[..., ~wrench], on_a[..., ~wrench], rtol=1e-9)
    # the mass is a unit, not an input: the network sees the same frames for A and B
    np.testing.assert_allclose(est.units_.to_inputs(b.to_numpy())[0], est.units_.to_inputs(a.to_numpy())[0], atol=1e-6)
    with pytest.raises(ValueError, match="body-mass channel 'body_mass' has 0.0 at row 3"):
        est.predict(a.assign(body_mass=np.where(np.arange(len(a)) == 3, 0.0, 70.0)))
    with pytest.raises(ValueError, match="targets include the body-mass channel"):
        small("gmoe", body_mass="body_mass", targets=["l_shoe_fz", "body_mass"]).fit(a, y)
    with pytest.raises(ValueError, match="no channel names"):
        small("gmoe", body_mass="body_mass", targets=[0]).fit(a.to_numpy(), y)


def _units_with_a_mass_channel():
    """FrameUnits of three channels (an angle, a force, the body mass) forecasting the first
    two, with the force divided by each frame's body weight."""
    from sklearn.preprocessing import StandardScaler

    from sklearn_gmoe.units import FrameUnits

    frames = pd.DataFrame({"angle": [0.1, 0.3, -0.2, 0.4], "l_shoe_fz": [700.0, 20.0, 350.0, 0.0],
                           "mass": [70.0, 70.0, 60.0, 60.0]})
    normalizer = BodyWeightNormalizer(mass="mass", columns=["l_shoe_fz"]).fit(frames)
    values = frames.to_numpy()
    scaler = StandardScaler().fit(normalizer.transform(frames).to_numpy())
    return frames, values, FrameUnits(scaler, [0, 1], normalizer, std_scale=np.array([2.0, 3.0]))


def test_frame_units_divide_the_wrenches_standardize_and_undo_both():
    frames, values, units = _units_with_a_mass_channel()
    inputs, weight = units.to_inputs(values)
    np.testing.assert_allclose(weight, frames["mass"] * 9.81)
    per_weight = frames["l_shoe_fz"] / weight
    expected = (per_weight - per_weight.mean()) / per_weight.std(ddof=0)
    np.testing.assert_allclose(inputs[:, 1], expected, rtol=1e-6)
    assert np.all(inputs[:, 2] == 0)  # the mass is a unit, not a signal
    np.testing.assert_array_equal(values, frames.to_numpy())  # the caller's frames untouched
    # a forecast of the inputs themselves comes back as the frames, in newtons (to the float32
    # resolution of the inputs: 1e-7 of a standard deviation of hundreds of newtons)
    back = units.to_units(inputs[:, None, :2].astype(np.float64), weight)
    np.testing.assert_allclose(back[:, 0], values[:, :2], rtol=1e-6, atol=1e-4)


def test_frame_units_scale_a_spread_without_the_mean_and_by_the_steps_calibration():
    frames, values, units = _units_with_a_mass_channel()
    _, weight = units.to_inputs(values)
    variance = np.ones((4, 2, 2))
    std = units.std_to_units(variance, weight)
    scale = units.scaler.scale_
    np.testing.assert_allclose(std[:, 0, 0], 2.0 * scale[0])  # step 1's calibration: 2
    np.testing.assert_allclose(std[:, 1, 0], 3.0 * scale[0])
    np.testing.assert_allclose(std[:, 1, 1], 3.0 * scale[1] * weight)  # newtons
    # steps and targets picked out: the same numbers
    np.testing.assert_array_equal(units.std_to_units(variance[:, :1, 1:], weight, steps=[1], targets=[1]),
                                  std[:, 1:, 1:])


def test_the_torch_twin_computes_the_same_units():
    frames, values, units = _units_with_a_mass_channel()
    twin = units.torch()
    windows = torch.as_tensor(values[:, None, :], dtype=torch.float32).repeat(1, 3, 1)  # window 3
    inputs, weight = twin.to_inputs(windows)
    expected_inputs, expected_weight = units.to_inputs(values)
    np.testing.assert_allclose(inputs[:, -1].numpy(), expected_inputs, rtol=1e-5, atol=1e-6)
    forecast = torch.as_tensor(expected_inputs[:, None, :2]).repeat(1, 2, 1)  # (4, horizon 2, 2)
    # float32 against float64: equal to 1e-5 of the values, and 1e-4 N where they are 0 N
    np.testing.assert_allclose(twin.to_units(forecast, weight).numpy(),
                               units.to_units(forecast.numpy(), expected_weight), rtol=1e-5, atol=1e-4)
    variance = torch.full((4, 2, 2), 0.25)
    np.testing.assert_allclose(twin.std_to_units(variance, weight).numpy(),
                               units.std_to_units(variance.numpy(), expected_weight), rtol=1e-5)


def test_a_channel_that_hardly_moves_is_standardized_on_the_scale_of_its_kind(recording, small):
    X, y = recording
    X = X.assign(jLeftBallFoot_rotx_val=1e-6 * np.sin(np.arange(len(X))))  # a sensor all but still
    est = small("gmoe", max_epochs=1, scale_floor=0.1).fit(X, y)
    angles = [i for i, c in enumerate(X.columns) if c.endswith("_val")]
    train = X.iloc[: round(0.8 * len(X))]
    raw = train.std(ddof=0).to_numpy()
    floor = 0.1 * np.median(raw[angles])
    i = X.columns.get_loc("jLeftBallFoot_rotx_val")
    assert raw[i] < floor and est.scaler_.scale_[i] == pytest.approx(floor)
    others = [j for j in range(X.shape[1]) if raw[j] >= 0.1 * np.median(raw[angles if j in angles else [j]])]
    np.testing.assert_allclose(est.scaler_.scale_[others], raw[others], rtol=1e-9)
    # forecasts still come back in the units of X
    j = list(est.target_names_).index("l_shoe_fz")
    assert abs(np.median(est.predict(X)[:, 0, j]) - np.median(X["l_shoe_fz"])) < 0.2 * X["l_shoe_fz"].std()

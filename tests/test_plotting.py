"""Figures: the panels, lines and units they draw."""

import sys

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PolyCollection

from sklearn_gmoe.channels import LEFT_SHOE_VERTICAL_FORCE, RIGHT_KNEE_FLEXION
from sklearn_gmoe.datasets import make_recording
from sklearn_gmoe import GMoERegressorClassifier
from sklearn_gmoe.reporting import forecast
from sklearn_gmoe.plotting import action_colors, plot_history, plot_horizon, plot_snapshot

CHANNELS = [RIGHT_KNEE_FLEXION, LEFT_SHOE_VERTICAL_FORCE]


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def fitted():
    X, y = make_recording(duration=40.0, random_state=5)
    model = GMoERegressorClassifier(horizon=5, targets=CHANNELS, body_mass=79.0, gate_hidden=(16,),
                                    expert_hidden=8, max_epochs=2, random_state=0)
    return model.fit(X, y), X, y


def fake_history(scale, epochs=3):
    return [{"train_loss": scale / e, "valid_loss": 1.5 * scale / e, "train_accuracy": 0.1 * e,
             "valid_accuracy": 0.1 * e + 0.05} for e in range(1, epochs + 1)]


def test_history_of_one_fit_draws_training_and_validation(fitted):
    model, _, _ = fitted
    fig = plot_history(model)
    panels = fig.axes[:5]
    assert [ax.get_title().split()[0] for ax in panels] == ["total", "action", "motion", "action",
                                                           "motion"]
    for ax in panels:
        lines = ax.get_lines()
        assert [line.get_linestyle() for line in lines] == ["-", "--"]
        assert list(lines[0].get_xdata()) == [1, 2]
    np.testing.assert_allclose(panels[0].get_lines()[0].get_ydata(),
                               model.history_[:, "train_loss"])
    np.testing.assert_allclose(panels[4].get_lines()[1].get_ydata(),
                               model.history_[:, "valid_mae"])


def test_history_of_several_trials_is_mean_and_band():
    trials = [fake_history(1.0), fake_history(3.0), fake_history(2.0, epochs=2)]
    fig = plot_history({"GMoE": trials, "LSTM": [fake_history(5.0)]})
    total = fig.axes[0]
    gmoe_train = total.get_lines()[0]
    # epoch 3 was reached by two trials only: (1/3 + 3/3) / 2
    np.testing.assert_allclose(gmoe_train.get_ydata(), [2.0, 1.0, (1 / 3 + 1) / 2])
    assert len(total.get_lines()) == 4  # two models, training and validation
    bands = [c for c in total.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 2  # only GMoE has several trials
    assert gmoe_train.get_color() != total.get_lines()[2].get_color()
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["GMoE training", "GMoE validation", "LSTM training", "LSTM validation"]
    # no motion values in this history: the motion panels stay empty
    assert fig.axes[2].get_lines() == []


def test_history_names_the_motion_loss_the_model_trained_on(fitted):
    model, _, _ = fitted
    assert model.motion_loss == "l1"  # the default: the absolute error, not the MSE
    assert "train_motion_mae" in model.history_[-1] and "train_motion_mse" not in model.history_[-1]
    fig = plot_history(model)
    title = fig.axes[2].get_title()
    assert "absolute error (MAE)" in title and "MSE" not in title
    np.testing.assert_allclose(fig.axes[2].get_lines()[0].get_ydata(),
                               model.history_[:, "train_motion_mae"])
    # the history alone names its loss too: the names are its keys
    assert plot_history(model.history_).axes[2].get_title() == title


def test_history_of_models_with_different_motion_losses_names_each():
    def motion_history(error, scale):
        return [{**row, f"train_motion_{error}": scale / e, f"valid_motion_{error}": 2 * scale / e}
                for e, row in enumerate(fake_history(scale), start=1)]

    both = {"GMoE": [motion_history("mae", 1.0), motion_history("mae", 2.0)],
            "paper": motion_history("mse", 3.0)}
    panel = plot_history(both).axes[2]
    assert panel.get_title().endswith("\nMAE: GMoE · MSE: paper")
    # each model's own column: the GMoE's mean over its trials, the paper's MSE
    lines = panel.get_lines()
    np.testing.assert_allclose(lines[0].get_ydata(), 1.5 / np.arange(1, 4))
    np.testing.assert_allclose(lines[2].get_ydata(), 3.0 / np.arange(1, 4))
    title = plot_history({"a": motion_history("mse", 1.0), "b": motion_history("mse", 2.0)}).axes[2]
    assert "MSE" in title.get_title() and "a:" not in title.get_title()  # one loss: said once


def test_history_rejects_what_is_not_a_history():
    with pytest.raises(TypeError, match="History"):
        plot_history("history")


def test_horizon_draws_a_line_per_model_and_metric():
    steps = np.arange(1, 4) / 25
    per_step = pd.concat([
        pd.DataFrame({"model": "GMoE", "kind": "network", "trial": trial, "lookahead_s": steps,
                      "accuracy": [0.9, 0.8, 0.7 + 0.1 * trial], "mae": [0.3, 0.4, 0.5]})
        for trial in (0, 1)
    ] + [pd.DataFrame({"model": "zero velocity", "kind": "reference", "trial": 0,
                       "lookahead_s": steps, "accuracy": np.nan, "mae": [0.2, 0.6, 0.9]})])
    fig = plot_horizon(per_step)
    accuracy, mae = fig.axes
    assert [line.get_label() for line in accuracy.get_lines()] == ["GMoE"]
    assert [line.get_label() for line in mae.get_lines()] == ["GMoE", "zero velocity"]
    np.testing.assert_allclose(accuracy.get_lines()[0].get_ydata(), [0.9, 0.8, 0.75])
    assert mae.get_lines()[1].get_linestyle() == "--"
    np.testing.assert_allclose(mae.get_lines()[1].get_xdata(), steps)


def test_horizon_draws_what_evaluate_per_step_returns(fitted):
    model, X, y = fitted
    metrics = model.evaluate(X, y, per_step=True)
    fig = plot_horizon(metrics)
    accuracy, mae = fig.axes
    steps = np.arange(1, model.horizon + 1)
    for ax, metric in ((accuracy, "accuracy"), (mae, "mae")):
        (line,) = ax.get_lines()
        np.testing.assert_allclose(line.get_ydata(), metrics[metric])
        np.testing.assert_allclose(line.get_xdata(), steps / 25.0)  # look-ahead at 25 Hz
    assert fig.legends == []  # one unnamed model: nothing to tell apart
    # another frame rate: the same values at other look-aheads
    np.testing.assert_allclose(plot_horizon(metrics, fs=10.0).axes[1].get_lines()[0].get_xdata(),
                               steps / 10.0)


def test_horizon_draws_per_step_metrics_by_model_and_trial():
    gmoe = [{"accuracy": np.array([0.9, 0.7]), "mae": np.array([0.2, 0.4])},
            {"accuracy": np.array([0.7, 0.5]), "mae": np.array([0.4, 0.6])}]
    lstm = {"accuracy": [0.6, 0.5], "mae": [0.5, 0.7], "coverage": [np.nan, np.nan]}
    fig = plot_horizon({"GMoE": gmoe, "LSTM": lstm})
    accuracy, mae = fig.axes
    assert [line.get_label() for line in mae.get_lines()] == ["GMoE", "LSTM"]
    np.testing.assert_allclose(accuracy.get_lines()[0].get_ydata(), [0.8, 0.6])  # mean of trials
    np.testing.assert_allclose(mae.get_lines()[1].get_ydata(), [0.5, 0.7])
    bands = [c for c in mae.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 1  # the two trials of GMoE
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["GMoE", "LSTM"]
    # a table with steps and no look-ahead reads them at fs
    table = pd.DataFrame({"model": "GMoE", "step": [1, 2, 3], "accuracy": 0.5, "mae": 0.3})
    np.testing.assert_allclose(plot_horizon(table, fs=5.0).axes[0].get_lines()[0].get_xdata(),
                               [0.2, 0.4, 0.6])


def test_horizon_rejects_what_it_cannot_draw():
    with pytest.raises(TypeError, match=r"evaluate\(per_step=True\).*got str"):
        plot_horizon("per step")
    with pytest.raises(TypeError, match="got list"):
        plot_horizon([0.9, 0.8])
    with pytest.raises(TypeError, match=r"per_step\['LSTM'\] must be .* got str"):
        plot_horizon({"GMoE": {"accuracy": np.ones(3), "mae": np.ones(3)}, "LSTM": "metrics"})
    with pytest.raises(ValueError, match=r"neither 'accuracy' nor 'mae' \(keys \['loss'\]"):
        plot_horizon({"loss": np.ones(3)})
    with pytest.raises(ValueError, match=r"of 'GMoE' must be arrays of shape \(horizon,\)"):
        plot_horizon({"GMoE": {"accuracy": np.ones(3), "mae": np.ones(4)}})
    with pytest.raises(ValueError, match=r"no column\(s\) \['mae'\]"):
        plot_horizon(pd.DataFrame({"model": "GMoE", "lookahead_s": [0.04], "accuracy": [0.9]}))
    with pytest.raises(ValueError, match="fs must be the frame rate"):
        plot_horizon({"accuracy": np.ones(3), "mae": np.ones(3)}, fs=0)


def test_snapshot_draws_probabilities_and_channels_in_units(fitted):
    model, X, y = fitted
    instants = [X.index[300], X.index[600]]
    fig = plot_snapshot(model, X, y, instants=instants, past=1.0)
    assert len(fig.axes) == 6  # 3 rows x 2 instants
    classes = list(model.classes_)
    colors = action_colors(classes)
    out = forecast(model, X)
    probabilities, knee, force = fig.axes[1], fig.axes[3], fig.axes[5]  # second instant
    assert probabilities.get_title() == f"t = {X.index[600]:.1f} s"
    lines = probabilities.get_lines()
    # one line and one set of circles per action, in the action's color
    for c, label in enumerate(classes):
        line, circles = lines[2 * c], lines[2 * c + 1]
        assert line.get_color() == circles.get_color() == colors[label]
        np.testing.assert_allclose(circles.get_ydata(), out.proba[600, :, c])
        np.testing.assert_allclose(line.get_ydata(), out.proba[575:601, 0, c])
    measured, predicted = knee.get_lines()[:2]
    np.testing.assert_allclose(measured.get_ydata(),
                               np.degrees(X[RIGHT_KNEE_FLEXION].to_numpy()[575:606]))
    np.testing.assert_allclose(predicted.get_ydata(), np.degrees(out.motion[600, :, 0]))
    np.testing.assert_allclose(predicted.get_xdata(), X.index[601:606])
    np.testing.assert_allclose(force.get_lines()[1].get_ydata(), out.motion[600, :, 1])
    assert "(deg)" in fig.axes[2].get_ylabel() and "(N)" in fig.axes[4].get_ylabel()


def test_snapshot_picks_instants_around_a_change_of_action(fitted):
    model, X, y = fitted
    fig = plot_snapshot(model, X, y, n_instants=3)
    times = [float(ax.get_title().split()[2]) for ax in fig.axes[:3]]
    labels = np.asarray(y)
    changes = X.index[np.flatnonzero(labels[1:] != labels[:-1]) + 1]
    assert np.min(np.abs(changes - times[1])) < 0.05  # the middle one is at a change
    np.testing.assert_allclose(np.diff(times), 1.0, atol=0.05)


def test_snapshot_needs_forecast_channels(fitted):
    model, X, y = fitted
    with pytest.raises(ValueError, match="does not forecast"):
        plot_snapshot(model, X, y, channels=["r_shoe_fz"])


def test_action_colors_are_the_papers_then_distinct():
    colors = action_colors(["none", "rotating", "standing", "walking", "lifting", "None"])
    assert [colors[a] for a in ("none", "rotating", "standing", "walking")] == [
        "black", "tab:blue", "tab:red", "tab:green"]
    assert colors["None"] == "black"
    assert colors["lifting"] not in {"black", "tab:blue", "tab:red", "tab:green"}
    labels = [f"a{i}" for i in range(11)]
    many = action_colors(labels)
    # eleven other actions, eleven colors, none of them the paper's
    assert len(set(many.values())) == 11
    assert not set(many.values()) & {"black", "tab:blue", "tab:red", "tab:green"}
    assert action_colors(labels) == many  # the same classes, the same colors
    # more actions than colors: every action still gets one
    assert set(action_colors([f"a{i}" for i in range(30)])) == {f"a{i}" for i in range(30)}


def test_missing_matplotlib_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match="pip install"):
        plot_history([{"train_loss": 1.0}])


def test_the_history_legend_covers_no_panel():
    # the paper's GMoE and the LSTM: their curves at epochs 1-2 sat under the legend
    models = {"GMoE": fake_history(1.0), "GMoE (paper)": fake_history(2.0),
              "LSTM": fake_history(3.0)}
    fig = plot_history(models)
    fig.canvas.draw()
    (legend,) = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert len(legend.get_texts()) == 6
    box = legend.get_window_extent()
    for ax in fig.axes:
        assert not box.overlaps(ax.get_window_extent()), ax.get_title()


def _lab(color):
    """CIE L*a*b* (D65) of a matplotlib color."""
    from matplotlib.colors import to_rgb

    rgb = np.array(to_rgb(color))
    linear = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    xyz = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722],
                    [0.0193, 0.1192, 0.9505]]) @ linear / [0.95047, 1.0, 1.08883]
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


#: The actions of the 2022-05-11 lifting log, whose snapshot drew two of them in colors hard
#: to tell apart (gold and olive, 26 apart in CIE76 delta-E).
LIFTING_ACTIONS = ["None", "bend-back", "bend-lowering", "bending", "fetching", "placing",
                   "rising", "standing", "stoop-back", "stoop-lowering", "stooping",
                   "straightening"]


@pytest.mark.parametrize("classes", [LIFTING_ACTIONS, [f"action {i}" for i in range(15)],
                                     ["none", "rotating", "standing", "walking",
                                      *(f"action {i}" for i in range(15))]],
                         ids=["lifting", "15-others", "paper-and-15-others"])
def test_many_actions_get_colors_clearly_apart(classes):
    from itertools import combinations

    from sklearn_gmoe.plotting import FORECAST_COLOR

    colors = {**action_colors(classes), "forecast marks": FORECAST_COLOR}
    distances = {(a, b): np.linalg.norm(_lab(colors[a]) - _lab(colors[b]))
                 for a, b in combinations(colors, 2)}
    closest = min(distances, key=distances.get)
    assert distances[closest] >= 30, (closest, colors[closest[0]], colors[closest[1]])

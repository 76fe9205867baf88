"""The two estimators' own parameters: the paper's network, the gate's learning rate, experts per action, scikit-learn's common checks."""

import numpy as np
import pytest
import torch
from sklearn.utils.estimator_checks import check_estimator

from sklearn_gmoe import GMoERegressorClassifier, LSTMRegressorClassifier
from sklearn_gmoe.datasets import make_recording


def test_paper_gmoe_is_the_papers_network(small):
    from sklearn_gmoe import PAPER_GMOE
    from sklearn_gmoe.channels import PAPER_TARGETS

    X, y = make_recording(duration=20.0, random_state=1)
    assert y.nunique() == 4
    est = GMoERegressorClassifier(**PAPER_GMOE, targets=PAPER_TARGETS)
    est.set_params(max_epochs=1, validation_fraction=0.0, random_state=0).fit(X, y)
    assert est.n_parameters_ == 2_212_604
    assert not est.module_.residual and est.module_.linear is None
    assert (est.window, est.lr, est.monitor, est.motion_loss) == (5, 1e-3, "valid_loss", "mse")


def test_linear_path_needs_the_residual(recording, small):
    X, y = recording
    with pytest.raises(ValueError, match="residual=True"):
        small("gmoe", residual=False).fit(X, y)


def test_the_gate_learns_at_its_own_rate(recording, small):
    X, y = recording
    est = small("gmoe", max_epochs=1, lr=1e-4, gate_lr=1e-3).fit(X, y)
    groups = est.optimizer_.param_groups
    gate = {id(p) for p in est.module_.gate.dense.parameters()}  # its linear path is fixed
    assert [g["lr"] for g in groups] == [1e-4, 1e-3]
    assert {id(p) for p in groups[1]["params"]} == gate
    assert not gate & {id(p) for p in groups[0]["params"]}
    one_rate = small("gmoe", max_epochs=1, lr=1e-4, gate_lr=None).fit(X, y)
    assert [g["lr"] for g in one_rate.optimizer_.param_groups] == [1e-4]


def test_experts_per_action_multiplies_the_experts(recording, small):
    X, y = recording
    one = small("gmoe", max_epochs=1).fit(X, y)
    two = small("gmoe", max_epochs=1, experts_per_action=2).fit(X, y)
    assert two.module_.n_experts == 2 * one.module_.n_experts == 2 * len(one.classes_)
    # an action's probability is the summed gate weight of its two experts
    Z = torch.as_tensor(two.units_.to_inputs(X.to_numpy())[0])
    windows = Z[np.arange(100, 110)[:, None] + np.arange(-4, 1)]
    with torch.no_grad():
        weights = two.module_.eval().gate(windows).exp().numpy()  # (10, 5, 8)
    pairs = weights.reshape(10, 5, len(two.classes_), 2).sum(axis=-1)
    np.testing.assert_allclose(two.predict_action_proba(X)[100:110], pairs, rtol=1e-5, atol=1e-7)


# The common checks fit on a few random rows: a window of one frame and a horizon of one, so
# that the frames are enough (with larger windows, or a gate standardized by its recording, the
# order and subset checks fail by design: a forecast depends on the frames before it).
SKORCH = "skorch's NeuralNet"


EXPECTED_FAILED_CHECKS = {
    "check_no_attributes_set_in_init": f"{SKORCH} sets history_, initialized_ and "
                                       f"virtual_params_ in __init__",
    "check_do_not_raise_errors_in_init_or_set_params": f"{SKORCH} builds its callbacks in "
                                                       f"set_params, which fails on a non-list",
    "check_set_params": f"{SKORCH} keeps its own state (_params_to_validate) among the "
                        f"parameters",
    "check_fit2d_1sample": "one frame holds no window and horizon: the error says so in those "
                           "words, not in n_samples",
}


@pytest.mark.parametrize("kind", ["gmoe", "lstm"])
def test_sklearn_common_checks(kind):
    tiny = dict(window=1, horizon=1, max_epochs=1, validation_fraction=0.0, random_state=0)
    # the forest gate of one frame, standardized by the fit: a frame's forecast reads it alone
    est = (GMoERegressorClassifier(gate_hidden=(4,), expert_hidden=2, gate_window=1,
                                   gate_standardize="fit", **tiny) if kind == "gmoe"
           else LSTMRegressorClassifier(action_hidden=(4,), motion_hidden=(4,), **tiny))
    check_estimator(est, expected_failed_checks=EXPECTED_FAILED_CHECKS)


def test_predict_tells_a_column_of_x_that_is_not_a_target_from_a_missing_one(recording, fitted):
    X, _ = recording
    assert "jRightKnee_roty_vel" in X.columns and "jRightKnee_roty_vel" not in fitted.target_names_
    with pytest.raises(ValueError, match=r"'jRightKnee_roty_vel' is a column of X but not a "
                                         r"forecast target of this model; its 4 targets are: "
                                         r"'jRightKnee_roty_val', 'jLeftHip_roty_val', "
                                         r"'l_shoe_fz', 'r_shoe_fz'"):
        fitted.predict(X.iloc[:20], targets=["l_shoe_fz", "jRightKnee_roty_vel"])
    with pytest.raises(ValueError, match=r"not in the columns of X: \['no_such_channel'\]"):
        fitted.predict(X.iloc[:20], targets=["no_such_channel"])

"""The steppers: a network fed one frame at a time gives its forward pass on the last window."""

import os
import threading
import time

import numpy as np
import pytest
import torch

from sklearn_gmoe.network import GMoENetwork, LSTMNetwork
from sklearn_gmoe.steppers import GMoEStepper, WindowStepper, _worker


def _networks(linear_window=None):
    torch.manual_seed(0)
    gmoe = GMoENetwork(n_channels=6, n_classes=3, n_targets=2, window=4, horizon=3, gate_hidden=(8, 8),
                       expert_hidden=5, experts_per_action=2, target_indices=(1, 4), residual=True,
                       linear=True, linear_gate=True, spread="laplace", linear_window=linear_window)
    lstm = LSTMNetwork(n_channels=6, n_classes=3, n_targets=2, window=4, horizon=3, action_hidden=(8,),
                       motion_hidden=(8,))
    for module in (gmoe, lstm):  # batch norms with statistics of their own, as after training
        for layer in module.modules():
            if isinstance(layer, torch.nn.BatchNorm1d):
                layer.running_mean.uniform_(-0.5, 0.5)
                layer.running_var.uniform_(0.5, 2.0)
        with torch.no_grad():
            for p in module.parameters():
                p.add_(0.1 * torch.randn_like(p))  # the zero-started output layers too
    return gmoe.eval(), lstm.eval()


@pytest.mark.parametrize("kind, linear_window", [("gmoe", None), ("gmoe", 7), ("gmoe", 2),
                                                  ("lstm", None)])
def test_a_stepper_gives_the_forward_pass_of_the_last_window(kind, linear_window):
    """Also with a linear path that reads more frames than the gate and the experts (the input
    window is then its 7), or fewer (2 of the 4)."""
    gmoe, lstm = _networks(linear_window)
    module = gmoe if kind == "gmoe" else lstm
    n = getattr(module, "input_window", 4)
    assert n == (7 if linear_window == 7 else 4)
    stepper = GMoEStepper.build(module, n, 6) if kind == "gmoe" else WindowStepper(module, n, 6)
    assert isinstance(stepper, GMoEStepper) == (kind == "gmoe")
    frames = torch.randn(12, 6)
    padded = torch.cat([frames[:1].repeat(n - 1, 1), frames])  # the first windows: the first frame
    for t in range(12):
        with torch.inference_mode():  # as the online predictor runs it
            proba, motion, variance = stepper.push(frames[t].numpy())
            expected = module(padded[None, t : t + n])
        np.testing.assert_allclose(proba, expected.log_proba[0].exp().numpy(), rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(motion, expected.motion[0].numpy(), rtol=1e-4, atol=1e-5)
        if kind == "gmoe":
            np.testing.assert_allclose(variance, expected.variance[0].numpy(), rtol=1e-4, atol=1e-6)
        else:
            assert variance is None
    stepper.reset()  # a new recording: its first frame fills the window
    with torch.inference_mode():
        proba, motion, _ = stepper.push(frames[5].numpy())
        expected = module(frames[5].repeat(n, 1)[None])
    np.testing.assert_allclose(motion, expected.motion[0].numpy(), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("linear_window", [None, 7])
def test_a_prepared_stepper_forecasts_to_the_bit_what_an_unprepared_one_does(linear_window):
    """``prepare`` starts the linear path's older frames in a worker thread (when it reads more
    frames than the experts: 7 of 4); the next push must use exactly those frames, also across a
    reset while the worker may still run."""
    gmoe, _ = _networks(linear_window)
    n = gmoe.input_window
    prepared, plain = GMoEStepper.build(gmoe, n, 6), GMoEStepper.build(gmoe, n, 6)
    frames = torch.randn(3 * n + 2, 6).numpy()
    for t, frame in enumerate(frames):
        if t == 2 * n:  # a new recording, the worker started on the old one
            prepared.reset()
            plain.reset()
        with torch.inference_mode():
            expected = plain.push(frame)[1].copy()
            got = prepared.push(frame)[1].copy()
            prepared.prepare()
        np.testing.assert_array_equal(got, expected)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_a_forked_process_computes_what_its_parents_worker_had_not(tmp_path):
    """A process forked while the worker's products are pending has no worker to finish them:
    its next push computes them (before, it would wait forever)."""
    gmoe, _ = _networks(7)
    stepper, plain = GMoEStepper.build(gmoe, 7, 6), GMoEStepper.build(gmoe, 7, 6)
    frames = torch.randn(10, 6).numpy()
    with torch.inference_mode():
        for frame in frames[:9]:
            stepper.push(frame)
            stepper.prepare()
            plain.push(frame)
        expected = plain.push(frames[9])[1]
        hold = threading.Event()
        _worker().submit(hold.wait)  # the worker busy: the next products stay pending
        stepper._wait()
        stepper.prepare()
        out = tmp_path / "motion.npy"
        child = os.fork()
        if child == 0:  # the child: push, save, leave
            try:
                np.save(out, stepper.push(frames[9])[1])
            finally:
                os._exit(0)
    deadline, finished = time.monotonic() + 30, False
    while not finished and time.monotonic() < deadline:
        finished = os.waitpid(child, os.WNOHANG) != (0, 0)
        time.sleep(0.01)
    hold.set()
    if not finished:
        os.kill(child, 9)
        os.waitpid(child, 0)
    assert finished, "the forked process waited for its parent's worker"
    np.testing.assert_array_equal(np.load(out), expected)


def test_the_gmoe_stepper_is_only_for_the_gmoe_network():
    _, lstm = _networks()
    assert GMoEStepper.build(lstm, 4, 6) is None


@pytest.mark.parametrize("kind", ["extra trees, summaries, 3 outputs", "random forest, 1 output"])
def test_folded_forest_equals_the_forests_probabilities(kind):
    from sklearn.ensemble import ExtraTreesClassifier, RandomForestClassifier
    from sklearn.pipeline import make_pipeline

    from sklearn_gmoe.preprocessing import WindowSummary
    from sklearn_gmoe.steppers import FoldedForest

    rng = np.random.default_rng(0)
    X = rng.normal(size=(600, 4 * 3))  # windows of 4 frames of 3 channels
    label = (X[:, 0] > 0).astype(int) + (X[:, 4] > 1)  # 3 actions
    if kind.startswith("extra"):
        y = np.stack([label, np.roll(label, 1), np.where(label == 2, 1, 3)], axis=1)  # 4 codes
        forest = make_pipeline(WindowSummary(3), ExtraTreesClassifier(7, min_samples_leaf=3, random_state=0))
    else:
        y = label
        forest = RandomForestClassifier(5, random_state=0)
    forest.fit(X, y)
    folded = FoldedForest.build(forest)
    assert folded is not None and FoldedForest.build(LinearRegressionLike()) is None
    rows = rng.normal(size=(50, 12))
    expected = forest.predict_proba(rows)
    got = [folded.predict_proba(rows[i : i + 1]) for i in range(len(rows))]
    if kind.startswith("extra"):
        for step in range(3):
            np.testing.assert_allclose(np.concatenate([g[step] for g in got]), expected[step], atol=1e-6)
            np.testing.assert_array_equal(folded.classes_[step], forest.classes_[step])
            # one array, a column per class code (5 codes: code 4 is no output's, 0 is not step 2's)
            mapped = np.stack([folded.mapped_proba(rows[i : i + 1], 5)[step] for i in range(len(rows))])
            np.testing.assert_allclose(mapped[:, forest.classes_[step]], expected[step], atol=1e-6)
            assert (np.delete(mapped, forest.classes_[step], axis=1) == 0).all()
    else:
        np.testing.assert_allclose(np.concatenate(got), expected, atol=1e-6)


class LinearRegressionLike:
    """Not a forest: FoldedForest does not know it."""

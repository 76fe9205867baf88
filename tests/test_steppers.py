"""The steppers: a network fed one frame at a time gives its forward pass on the last window."""

import numpy as np
import pytest
import torch

from sklearn_gmoe.network import GMoENetwork, LSTMNetwork
from sklearn_gmoe.steppers import GMoEStepper, WindowStepper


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
        np.testing.assert_allclose(proba, expected[0][0].exp().numpy(), rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(motion, expected[1][0].numpy(), rtol=1e-4, atol=1e-5)
        if kind == "gmoe":
            np.testing.assert_allclose(variance, expected[2][0].numpy(), rtol=1e-4, atol=1e-6)
        else:
            assert variance is None
    stepper.reset()  # a new recording: its first frame fills the window
    with torch.inference_mode():
        proba, motion, _ = stepper.push(frames[5].numpy())
        expected = module(frames[5].repeat(n, 1)[None])
    np.testing.assert_allclose(motion, expected[1][0].numpy(), rtol=1e-4, atol=1e-5)


def test_the_gmoe_stepper_is_only_for_the_gmoe_network():
    _, lstm = _networks()
    assert GMoEStepper.build(lstm, 4, 6) is None

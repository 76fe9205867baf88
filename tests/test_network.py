"""The networks: the paper's parameter counts, the mixture, the gradient routing, the LSTM cell."""

import pytest
import torch
from torch import nn

from sklearn_gmoe.network import Forecast, GMoENetwork, GuidedLoss, LSTMNetwork, _LSTM


def _trainable(module):
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def _keras_lstm(n_in, units):
    return 4 * (units * (n_in + units) + units)


def _dense(n_in, n_out):
    return n_in * n_out + n_out


def test_gmoe_has_the_papers_parameter_count():
    # 144 channels, 4 actions, 78 targets, window 5, horizon 25: the paper's 2.21 M.
    gate = _dense(5 * 144, 1024) + 2 * 1024 + _dense(1024, 512) + 2 * 512 + _dense(512, 25 * 4)
    expert = _keras_lstm(144, 78) + 2 * 78 + _dense(78, 25 * 78)
    count = _trainable(GMoENetwork(144, 4, 78))
    assert count == gate + 4 * expert
    assert round(count / 1e6, 2) == 2.21


def test_lstm_baseline_has_the_papers_parameter_count():
    def stack(units):
        total, width = 0, 144
        for u in units:
            total += _keras_lstm(width, u) + 2 * u
            width = u
        return total

    expected = (
        stack((512, 256, 128, 16)) + _dense(16, 25 * 4) + stack((512, 256, 128, 64)) + _dense(5 * 64, 25 * 78)
    )
    count = _trainable(LSTMNetwork(144, 4, 78))
    assert count == expected
    assert round(count / 1e6, 2) == 5.35


def test_keras_style_lstm_matches_torch_lstm():
    torch.manual_seed(0)
    ours = _LSTM(6, 4)
    reference = nn.LSTM(6, 4, batch_first=True)
    with torch.no_grad():
        reference.weight_ih_l0.copy_(ours.weight_ih.T)
        reference.weight_hh_l0.copy_(ours.weight_hh[0].T)
        reference.bias_ih_l0.copy_(ours.bias[0])
        reference.bias_hh_l0.zero_()
    x = torch.randn(3, 5, 6)
    expected, _ = reference(x)
    torch.testing.assert_close(ours(x)[0], expected)


def test_batched_experts_equal_separate_lstms():
    torch.manual_seed(0)
    batched = _LSTM(6, 4, n_experts=3)
    x = torch.randn(2, 5, 6)
    out = batched(x)
    for e in range(3):
        single = _LSTM(6, 4)
        with torch.no_grad():
            single.weight_ih.copy_(batched.weight_ih.reshape(6, 3, 16)[:, e])
            single.weight_hh.copy_(batched.weight_hh[e : e + 1])
            single.bias.copy_(batched.bias[e : e + 1])
        torch.testing.assert_close(out[e], single(x)[0])


def _small_gmoe(**kwargs):
    torch.manual_seed(0)
    net = GMoENetwork(6, 3, 2, window=4, horizon=5, gate_hidden=(8,), expert_hidden=4, **kwargs)
    return net.eval()


def test_action_probabilities_sum_to_one_at_every_step():
    net = _small_gmoe()
    x = torch.randn(7, 4, 6)
    out = net(x)
    log_proba, motion = out.log_proba, out.motion
    assert log_proba.shape == (7, 5, 3) and motion.shape == (7, 5, 2)
    torch.testing.assert_close(log_proba.exp().sum(-1), torch.ones(7, 5))
    # a softmax over the actions of each step of the gate's output, not over the steps
    torch.testing.assert_close(log_proba, torch.log_softmax(net.gate.dense(x).reshape(7, 5, 3), dim=-1))


def test_a_certain_gate_selects_its_expert():
    net = _small_gmoe()
    x = torch.randn(7, 4, 6)
    experts = net.experts(net.experts.states(x))
    last = net.gate.dense[-1]
    with torch.no_grad():
        last.weight.zero_()
        bias = torch.full((5, 3), -50.0)
        bias[:, 1] = 50.0  # every step: action 1
        last.bias.copy_(bias.flatten())
    out = net(x)
    log_proba, motion = out.log_proba, out.motion
    torch.testing.assert_close(log_proba.exp()[..., 1], torch.ones(7, 5))
    torch.testing.assert_close(motion, experts[1])


def test_motion_is_the_gate_weighted_sum_of_the_experts():
    net = _small_gmoe()
    x = torch.randn(7, 4, 6)
    out = net(x)
    log_proba, motion = out.log_proba, out.motion
    experts = net.experts(net.experts.states(x))
    expected = sum(log_proba.exp()[..., i, None] * experts[i] for i in range(3))
    torch.testing.assert_close(motion, expected)


def test_experts_learn_only_from_the_motion_loss():
    net = _small_gmoe().train()
    x = torch.randn(8, 4, 6)
    actions = torch.randint(0, 3, (8, 5))
    motion_true = torch.randn(8, 5, 2)
    _, action_loss, motion_loss = GuidedLoss()(net(x), (actions, motion_true))
    expert_params = list(net.experts.parameters())
    gate_params = list(net.gate.parameters())
    from_actions = torch.autograd.grad(action_loss, expert_params + gate_params, allow_unused=True, retain_graph=True)
    assert all(g is None or torch.all(g == 0) for g in from_actions[: len(expert_params)])
    assert any(g is not None and torch.any(g != 0) for g in from_actions[len(expert_params) :])
    from_motion = torch.autograd.grad(motion_loss, gate_params)
    assert any(torch.any(g != 0) for g in from_motion)


def test_experts_per_action_split_each_actions_probability():
    torch.manual_seed(0)
    net = GMoENetwork(6, 3, 2, window=4, horizon=5, gate_hidden=(8,), expert_hidden=4, experts_per_action=2)
    net.eval()
    x = torch.randn(7, 4, 6)
    log_proba = net(x).log_proba
    gate = torch.softmax(net.gate.dense(x).reshape(7, 5, 6), dim=-1)
    torch.testing.assert_close(log_proba.exp(), gate.reshape(7, 5, 3, 2).sum(-1))
    assert net.experts.lstm.weight_hh.shape[0] == 6


@pytest.mark.parametrize("b1, b2", [(1.0, 0.2), (0.5, 2.0)])
def test_guided_loss_is_b1_cross_entropy_plus_b2_mse(b1, b2):
    torch.manual_seed(0)
    logits = torch.randn(4, 5, 3)
    motion = torch.randn(4, 5, 2)
    actions = torch.randint(0, 3, (4, 5))
    motion_true = torch.randn(4, 5, 2)
    total, l1, l2 = GuidedLoss(b1, b2)(Forecast(torch.log_softmax(logits, -1), motion), (actions, motion_true))
    ce = nn.functional.cross_entropy(logits.reshape(20, 3), actions.reshape(20))
    mse = ((motion - motion_true) ** 2).mean()
    torch.testing.assert_close(l1, ce)
    torch.testing.assert_close(l2, mse)
    torch.testing.assert_close(total, b1 * ce + b2 * mse)


@pytest.mark.parametrize(
    "net",
    [
        GMoENetwork(6, 3, 2, window=4, horizon=5, gate_hidden=(8,), expert_hidden=4, experts_per_action=2),
        LSTMNetwork(6, 3, 2, window=4, horizon=5, action_hidden=(8, 4), motion_hidden=(8, 4)),
    ],
    ids=["gmoe", "lstm"],
)
def test_the_action_part_alone_gives_the_same_actions(net):
    net.eval()
    x = torch.randn(7, 4, 6)
    torch.testing.assert_close(net.action_log_proba(x), net(x).log_proba)


def _residual_gmoe(linear=False):
    torch.manual_seed(0)
    return GMoENetwork(6, 3, 2, window=4, horizon=5, gate_hidden=(16,), expert_hidden=8,
                       target_indices=[4, 1], residual=True, linear=linear).eval()


@pytest.mark.parametrize("linear", [False, True])
def test_an_untrained_residual_network_forecasts_zero_velocity(linear):
    net = _residual_gmoe(linear)
    x = torch.randn(7, 4, 6)
    motion = net(x).motion
    expected = x[:, -1, [4, 1]][:, None, :].expand(7, 5, 2)
    torch.testing.assert_close(motion, expected, rtol=0, atol=0)
    # ... and an expert's output is a change from that last frame, for every expert
    with torch.no_grad():
        net.experts.head.bias.fill_(0.5)
    torch.testing.assert_close(net(x).motion, expected + 0.5)


def test_the_linear_path_is_shared_by_all_experts():
    net = _residual_gmoe(linear=True)
    x = torch.randn(7, 4, 6)
    with torch.no_grad():
        net.linear.bias.copy_(torch.arange(10.0))
    out = net(x, return_experts=True)
    motion, experts = out.motion, out.experts
    shift = torch.arange(10.0).reshape(5, 2)
    torch.testing.assert_close(motion, x[:, -1, [4, 1]][:, None, :] + shift)
    torch.testing.assert_close(experts, (x[:, -1, [4, 1]][:, None, :] + shift).expand(3, 7, 5, 2))


def test_a_longer_linear_window_is_read_by_the_linear_path_alone():
    """With linear_window=7 and window=4 the input is 7 frames: the gate and the experts read the
    last 4, the linear path all 7. Changing the 3 oldest frames changes no action probability
    and moves the forecast by the linear path's response to the change, and nothing else."""
    torch.manual_seed(0)
    net = GMoENetwork(n_channels=6, n_classes=3, n_targets=2, window=4, horizon=5, gate_hidden=(8,),
                      expert_hidden=5, target_indices=(4, 1), residual=True, linear=True,
                      linear_gate=True, linear_window=7).eval()
    assert net.input_window == 7 and net.linear.in_features == 7 * 6
    assert net.gate.dense[1].in_features == 4 * 6 and net.gate.linear.in_features == 4 * 6
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.1 * torch.randn_like(p))
    x = torch.randn(3, 7, 6)
    moved = x.clone()
    moved[:, :3] += torch.randn(3, 3, 6)
    with torch.no_grad():
        (log_proba, motion), (moved_log_proba, moved_motion) = ((out.log_proba, out.motion)
                                                                for out in (net(x), net(moved)))
        response = (net.linear(moved.flatten(1)) - net.linear(x.flatten(1))).reshape(3, 5, 2)
    torch.testing.assert_close(moved_log_proba, log_proba)
    torch.testing.assert_close(moved_motion - motion, response)
    assert response.abs().min() > 0


@pytest.mark.parametrize("experts_per_action", [1, 2])
def test_an_untrained_linear_gate_is_its_linear_path(experts_per_action):
    torch.manual_seed(0)
    net = GMoENetwork(6, 3, 2, window=4, horizon=5, gate_hidden=(16,), expert_hidden=8,
                      experts_per_action=experts_per_action, linear_gate=True).eval()
    x = torch.randn(7, 4, 6)
    weight = torch.randn(5 * 3 * experts_per_action, 24)
    with torch.no_grad():
        net.gate.linear.weight.copy_(weight)
    expected = torch.log_softmax((x.flatten(1) @ weight.T).reshape(7, 5, 3 * experts_per_action), dim=-1)
    out = net(x, return_experts=True)
    log_proba, log_weights = out.log_proba, out.log_weights
    torch.testing.assert_close(log_weights, expected)
    actions = torch.logsumexp(expected.reshape(7, 5, 3, experts_per_action), dim=-1)
    torch.testing.assert_close(log_proba, actions)
    torch.testing.assert_close(net.action_log_proba(x), actions)


def test_a_residual_network_needs_its_target_positions():
    with pytest.raises(ValueError, match="target_indices"):
        GMoENetwork(6, 3, 2, residual=True)


@pytest.mark.parametrize("motion_loss", ["mse", "l1"])
def test_competitive_loss_reaches_each_expert_only_through_its_own_error(motion_loss):
    torch.manual_seed(0)
    log_weights = torch.log_softmax(torch.randn(4, 5, 3), dim=-1)
    experts = torch.randn(3, 4, 5, 2, requires_grad=True)
    motion_true = torch.randn(4, 5, 2)
    actions = torch.zeros(4, 5, dtype=torch.int64)
    mixture = (log_weights.exp().permute(2, 0, 1)[..., None] * experts).sum(0)
    loss = GuidedLoss(b1=0.0, b2=1.0, mixture="competitive", motion_loss=motion_loss)
    forecast = Forecast(log_weights, mixture, log_weights=log_weights, experts=experts)
    _, _, motion_loss_value = loss(forecast, (actions, motion_true))
    (grad,) = torch.autograd.grad(motion_loss_value, experts)
    # d/dy_i of mean_n,k sum_i p_i mean_c err(y_i - y) = p_i err'(y_i - y) / (n k c)
    error = experts.detach() - motion_true
    derivative = 2 * error if motion_loss == "mse" else torch.sign(error)
    weights = log_weights.exp().permute(2, 0, 1)[..., None]
    torch.testing.assert_close(grad, weights * derivative / (4 * 5 * 2))
    # Moving another expert's forecast leaves expert 0's gradient as it is (cooperative: not).
    moved = experts.detach().clone()
    moved[1:] += 3.0
    moved.requires_grad_(True)
    _, _, again = loss(forecast._replace(experts=moved), (actions, motion_true))
    torch.testing.assert_close(torch.autograd.grad(again, moved)[0][0], grad[0])
    cooperative = GuidedLoss(b1=0.0, b2=1.0, motion_loss=motion_loss)

    def expert0_grad(forecasts):
        forecasts = forecasts.detach().clone().requires_grad_(True)
        mix = (weights * forecasts).sum(0)
        _, _, value = cooperative(Forecast(log_weights, mix), (actions, motion_true))
        return torch.autograd.grad(value, forecasts)[0][0]

    assert not torch.allclose(expert0_grad(experts), expert0_grad(moved))


def test_competitive_loss_weighs_each_experts_error_by_its_probability():
    log_weights = torch.log(torch.tensor([[[0.25, 0.75]]]))  # (1, 1, 2)
    experts = torch.tensor([1.0, 3.0]).reshape(2, 1, 1, 1)
    truth = torch.zeros(1, 1, 1)
    actions = torch.zeros(1, 1, dtype=torch.int64)
    for kind, expected in [("mse", 0.25 * 1 + 0.75 * 9), ("l1", 0.25 * 1 + 0.75 * 3)]:
        loss = GuidedLoss(b1=0.0, b2=1.0, mixture="competitive", motion_loss=kind)
        _, _, value = loss(Forecast(log_weights, None, log_weights=log_weights, experts=experts),
                           (actions, truth))
        assert value.item() == pytest.approx(expected)


def test_scaling_the_experts_scales_their_corrections_of_the_shared_part_at_each_step():
    """Factor 0: the shared part alone; 1: as before; 0.3: the shared part plus 0.3 of the
    experts' correction, whatever the gate says."""
    net = _residual_gmoe(linear=True)
    with torch.no_grad():
        net.experts.head.weight.normal_()
        net.experts.head.bias.normal_()
        net.linear.bias.normal_()
    x = torch.randn(7, 4, 6)
    before = net(x).motion
    shared = net.shared_forecast(x).expand(7, 5, 2)
    net.scale_experts([0.0, 1.0, 0.3, 0.0, 1.0])
    after = net(x).motion
    torch.testing.assert_close(after[:, [0, 3]], shared[:, [0, 3]])
    torch.testing.assert_close(after[:, [1, 4]], before[:, [1, 4]])
    torch.testing.assert_close(after[:, 2], shared[:, 2] + 0.3 * (before[:, 2] - shared[:, 2]))
    assert not torch.allclose(before[:, 0], shared[:, 0])


def test_the_forecast_fields_not_asked_for_are_none():
    """Every network returns a Forecast: its optional fields None unless asked for, whatever
    the options (no caller counts the outputs)."""
    torch.manual_seed(0)
    x = torch.randn(7, 4, 6)
    lstm = LSTMNetwork(6, 3, 2, window=4, horizon=5, action_hidden=(8, 4), motion_hidden=(8, 4)).eval()
    plain = _small_gmoe()
    spread = _small_gmoe(spread="laplace", residual=True, target_indices=(4, 1))
    for out in (lstm(x), plain(x), plain(x, return_spread=False), spread(x, return_spread=False)):
        assert isinstance(out, Forecast) and out.log_proba.shape == (7, 5, 3) and out.motion.shape == (7, 5, 2)
        assert out.variance is out.log_weights is out.experts is out.log_scales is None
    out = spread(x)
    assert out.variance.shape == (7, 5, 2) and out.log_weights is out.experts is out.log_scales is None
    out = spread(x, return_experts=True)
    assert out.log_weights.shape == (7, 5, 3)
    assert out.experts.shape == out.log_scales.shape == (3, 7, 5, 2)
    assert plain(x, return_experts=True).log_scales is None


def test_the_network_is_its_parts():
    """The forward pass is the parts': the gate's weights mix the experts' forecasts, on top of
    the shared part (the last frame and the linear path)."""
    torch.manual_seed(0)
    net = GMoENetwork(6, 3, 2, window=4, horizon=5, gate_hidden=(8,), expert_hidden=4, target_indices=(4, 1),
                      residual=True, linear=True, linear_gate=True, linear_window=6).eval()
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.1 * torch.randn_like(p))
    x = torch.randn(7, 6, 6)
    out = net(x, return_experts=True)
    weights = net.gate(x)  # reads the last 4 frames
    torch.testing.assert_close(weights, net.gate(x[:, -4:]))
    experts = net.experts(net.experts.states(x[:, -4:]))
    shared = x[:, -1, [4, 1]][:, None] + net.linear.forecast(x)
    torch.testing.assert_close(out.log_weights, weights)
    torch.testing.assert_close(out.experts, experts + shared)
    torch.testing.assert_close(out.motion, (weights.exp().permute(2, 0, 1)[..., None] * experts).sum(0) + shared)
    # in float64 where the estimator computes in it: the same map, to float32's precision
    torch.testing.assert_close(net.linear.forecast(x.double()).float(), net.linear.forecast(x))


def test_a_network_saved_before_the_parts_loads():
    """The names of the layout before the parts (gate.1.weight, linear_gate., expert_lstm., ...)
    load into the parts."""
    net = _small_gmoe(linear_gate=True, spread="gaussian")
    old = {}
    for name, tensor in net.state_dict().items():
        name = name.replace("gate.dense.", "gate.").replace("gate.linear.", "linear_gate.")
        old[name.replace("experts.", "expert_")] = tensor + 1.0 if tensor.is_floating_point() else tensor
    assert "gate.1.weight" in old and "expert_norm.norm.running_mean" in old and "linear_gate.bias" in old
    fresh = _small_gmoe(linear_gate=True, spread="gaussian")
    fresh.load_state_dict(old)
    for name, tensor in fresh.state_dict().items():
        assert GMoENetwork.parameter_name(name) == name
        torch.testing.assert_close(tensor, net.state_dict()[name] + 1.0 if tensor.is_floating_point() else tensor)
    assert GMoENetwork.parameter_name("expert_spread.weight") == "experts.spread.weight"
    assert GMoENetwork.parameter_name("gate.4.bias") == "gate.dense.4.bias"


def _trained_like(net):
    """``net`` with every parameter and batch-norm statistic moved off its start, in eval mode."""
    torch.manual_seed(1)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.3 * torch.randn_like(p))
        for name, buffer in net.named_buffers():
            if name.endswith("running_mean"):
                buffer.normal_()
            elif name.endswith("running_var"):
                buffer.uniform_(0.5, 2.0)
    return net.eval()


def test_each_parts_folded_form_is_its_forward_pass():
    """fold is the part at inference for one window: the gate's dense layers (batch norms folded
    in, no dropout) and linear path give its logits, the experts' reordered LSTMs and folded heads
    their forecasts and log-scales, the linear path's transposed weights its change."""
    net = _trained_like(GMoENetwork(6, 3, 2, window=4, horizon=5, gate_hidden=(8, 7), expert_hidden=4,
                                    target_indices=(4, 1), residual=True, linear=True, linear_gate=True,
                                    spread="gaussian", linear_window=6))
    x = torch.randn(1, 6, 6)
    with torch.no_grad():
        layers, linear = net.gate.fold()
        logits = x[:, -4:].flatten(1)
        for weight, bias, relu in layers:
            logits = logits @ weight + bias
            logits = logits.relu() if relu else logits
        logits = logits + x[:, -4:].flatten(1) @ linear[0] + linear[1]
        torch.testing.assert_close(torch.log_softmax(logits.reshape(1, 5, 3), -1), net.gate(x))

        folded = net.experts.fold()
        hidden = 4
        h = torch.zeros(3, 1, hidden)
        c = torch.zeros(3, 1, hidden)
        for frame in x[0, -4:]:
            gates = (frame @ folded["w_ih"] + folded["bias"]).reshape(3, 1, 4 * hidden)
            gates = torch.tanh(gates + torch.bmm(h, folded["w_hh"]))
            i, f, o = ((gates[..., k * hidden : (k + 1) * hidden] + 1) / 2 for k in range(3))
            c = f * c + i * gates[..., 3 * hidden :]
            h = o * torch.tanh(c)
        out = torch.baddbmm(folded["head_bias"], h, folded["head_weight"])  # (experts, 1, 2 * 10)
        states = net.experts.states(x)
        torch.testing.assert_close(out[..., :10].reshape(3, 1, 5, 2), net.experts(states))
        torch.testing.assert_close(out[..., 10:].reshape(3, 1, 5, 2), net.experts.log_scales(states))

        weight, bias = net.linear.fold()
        torch.testing.assert_close((x.flatten(1) @ weight + bias).reshape(1, 5, 2), net.linear.forecast(x))


def test_a_gate_without_a_folded_form_runs_as_it_is():
    from sklearn_gmoe.steppers import GMoEStepper

    net = _small_gmoe()
    assert GMoEStepper.build(net, 4, 6) is not None
    net.gate.dense.insert(2, nn.Tanh())  # a layer fold does not know
    assert net.gate.fold() is None and GMoEStepper.build(net, 4, 6) is None

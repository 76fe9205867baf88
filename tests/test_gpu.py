"""Models on a GPU (``device="cuda"``): fit, predictions, online, export and model files, against
the same weights on the CPU; a model file of a GPU fit loads and predicts on a CPU-only machine.

The tests marked ``needs_cuda`` run only where torch sees a CUDA GPU (CI has none;
``benchmarks/gpu_check.sh`` runs them); the others run everywhere, with CUDA hidden where
there is one.
"""

import json
import warnings

import numpy as np
import pytest
import torch
from safetensors import safe_open
from skorch.exceptions import DeviceWarning

from sklearn_gmoe import GMoERegressorClassifier, LSTMRegressorClassifier, load, save
from sklearn_gmoe.datasets import make_recording
from sklearn_gmoe.online import OnlinePredictor

needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(),
                                reason="needs a CUDA GPU (benchmarks/gpu_check.sh runs these)")

SMALL = dict(window=3, horizon=4, targets=["l_shoe_fz", "r_shoe_fz"], max_epochs=1, random_state=0)
N_STEPPED = 40  # frames stepped one by one


def gmoe(**kwargs):
    return GMoERegressorClassifier(**{**SMALL, "gate_hidden": (8,), "expert_hidden": 4, **kwargs})


def lstm(**kwargs):
    return LSTMRegressorClassifier(**{**SMALL, "action_hidden": (8,), "motion_hidden": (8,),
                                      **kwargs})


@pytest.fixture(scope="module")
def recording():
    return make_recording(duration=30.0, random_state=0)


@pytest.fixture(scope="module")
def cpu_model(recording):
    return gmoe().fit(*recording)


@pytest.fixture
def no_cuda(monkeypatch):
    """This machine as one without CUDA, whatever it has."""
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)


def saved_device(path):
    with safe_open(path, framework="pt") as handle:
        return json.loads(handle.metadata()["model"])["estimator"]["params"]["device"]


def devices(est):
    return {param.device.type for param in est.module_.parameters()}


def outputs(est, X, y):
    """Every prediction of a fitted estimator on X: a dict of arrays."""
    out = {"predict": est.predict(X), "predict_proba": est.predict_proba(X),
           "predict_action_proba": est.predict_action_proba(X)}
    if getattr(est, "uncertainty", False):
        out["std"] = est.predict(X, return_std=True)[1]
        out["interval"] = np.stack(est.predict_interval(X))
    metrics = est.evaluate(X, y)
    out.update({f"evaluate {name}": np.asarray(value) for name, value in metrics.items()})
    return out


def in_scale(motion, est):
    """A forecast (or its spread) in units of each target's scale, ``error_scale_``."""
    return motion / np.asarray(est.error_scale_)


def assert_float32_close(actual, expected, est):
    """Equal to float32 rounding, 1e-4 relative or absolute (the motion and its spread in
    units of each target's scale)."""
    for name, value in expected.items():
        got = actual[name]
        if name in ("predict", "std", "interval"):
            got, value = in_scale(got, est), in_scale(value, est)
        np.testing.assert_allclose(got, value, rtol=1e-4, atol=1e-4, err_msg=name)


def step_all(est, X):
    """The predictor and its motion and action probabilities over the first frames of X."""
    online = OnlinePredictor(est)
    forecasts = [online.step(X.iloc[t]) for t in range(N_STEPPED)]
    return (online, np.stack([f.motion for f in forecasts]),
            np.stack([f.action_proba for f in forecasts]))


# ------------------------------------------------------------------ everywhere (CUDA hidden)
def test_a_model_file_of_a_gpu_fit_loads_and_predicts_on_a_cpu_only_machine(
        recording, cpu_model, tmp_path, monkeypatch, no_cuda):
    """What a fit with device="cuda" writes (the weights are CPU copies, the parameter says
    "cuda") loads on a machine without CUDA: on the CPU, with a warning, predicting as before."""
    X, y = recording
    path = tmp_path / "gpu.safetensors"
    monkeypatch.setattr(cpu_model, "device", "cuda")
    save(cpu_model, path, optimizer=True)
    monkeypatch.setattr(cpu_model, "device", "cpu")
    assert saved_device(path) == "cuda"

    with pytest.warns(DeviceWarning, match=r"device='cuda', which this machine lacks .*"
                                           r"runs on the CPU, device='cpu'"):
        loaded = load(path)
    assert loaded.device == "cpu" and devices(loaded) == {"cpu"}
    expected = outputs(cpu_model, X, y)
    for name, value in outputs(loaded, X, y).items():
        np.testing.assert_array_equal(value, expected[name], err_msg=name)
    _, motion, _ = step_all(loaded, X)
    np.testing.assert_allclose(motion, expected["predict"][:N_STEPPED], rtol=1e-4, atol=1e-4)
    # it trains on there too, from the saved optimizer state, and saves as a CPU model
    loaded.set_params(warm_start=True).fit(X, y)
    assert len(loaded.history_) == len(cpu_model.history_) + 1
    save(loaded, tmp_path / "again.safetensors")
    assert saved_device(tmp_path / "again.safetensors") == "cpu"


def test_load_runs_the_model_on_the_device_asked_for(recording, cpu_model, tmp_path, monkeypatch,
                                                     no_cuda):
    X, _ = recording
    path = tmp_path / "gpu.safetensors"
    monkeypatch.setattr(cpu_model, "device", "cuda")
    save(cpu_model, path)
    monkeypatch.setattr(cpu_model, "device", "cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # asked for: no warning
        for device in ("cpu", torch.device("cpu")):
            loaded = load(path, device=device)
            assert loaded.device == "cpu" and devices(loaded) == {"cpu"}
    np.testing.assert_array_equal(loaded.predict(X), cpu_model.predict(X))
    monkeypatch.setattr(cpu_model, "device", torch.device("cpu"))
    save(cpu_model, tmp_path / "again.safetensors")  # a torch.device is saved as its name
    assert saved_device(tmp_path / "again.safetensors") == "cpu"

    with pytest.raises(ValueError, match=r"device='cuda'\): this machine has no such device "
                                         r"\(torch.cuda.is_available\(\) is False.*device='cpu'"):
        load(path, device="cuda")
    with pytest.raises(ValueError, match=r"device='gpu' is not a torch device: give 'cpu', 'cuda'"):
        load(path, device="gpu")


# ------------------------------------------------------------------ on a GPU
@needs_cuda
@pytest.mark.parametrize("make", [gmoe, lstm], ids=["gmoe", "lstm"])
def test_a_gpu_fit_predicts_as_its_weights_do_on_the_cpu(recording, tmp_path, monkeypatch, make):
    X, y = recording
    est = make(device="cuda").fit(X, y)
    assert devices(est) == {"cuda"}
    on_gpu = outputs(est, X, y)
    path = tmp_path / "model.safetensors"
    save(est, path, optimizer=True)
    assert saved_device(path) == "cuda"

    again = load(path)  # on the GPU, as fitted
    assert again.device == "cuda" and devices(again) == {"cuda"}
    assert_float32_close(outputs(again, X, y), on_gpu, est)
    on_cpu = load(path, device="cpu")
    assert devices(on_cpu) == {"cpu"}
    assert_float32_close(outputs(on_cpu, X, y), on_gpu, est)
    with monkeypatch.context() as patch:  # the same file on a machine without CUDA
        patch.setattr(torch.cuda, "is_available", lambda: False)
        with pytest.warns(DeviceWarning, match="which this machine lacks"):
            elsewhere = load(path)
    assert elsewhere.device == "cpu"
    assert_float32_close(outputs(elsewhere, X, y), on_gpu, est)
    # training goes on on the GPU from the saved optimizer state
    again.set_params(warm_start=True).fit(X, y)
    assert devices(again) == {"cuda"} and len(again.history_) == len(est.history_) + 1


@needs_cuda
def test_a_gpu_fit_leaves_the_callers_random_generators_as_they_were(recording):
    cpu, gpu = torch.random.get_rng_state(), torch.cuda.get_rng_state()
    gmoe(device="cuda").fit(*recording)
    assert torch.equal(torch.random.get_rng_state(), cpu)
    assert torch.equal(torch.cuda.get_rng_state(), gpu)


@needs_cuda
@pytest.mark.parametrize("make", [gmoe, lstm], ids=["gmoe", "lstm"])
def test_online_on_a_gpu_fit_equals_batch(recording, make):
    """The GMoE steps on the CPU from its folded weights; other networks run on the GPU."""
    X, y = recording
    est = make(device="cuda").fit(X, y)
    online, motion, proba = step_all(est, X)
    stepper = online._stepper
    if make is gmoe:
        assert stepper.device.type == "cpu" and stepper.w_ih.device.type == "cpu"
    else:
        assert stepper.device.type == "cuda"
    np.testing.assert_allclose(motion, est.predict(X)[:N_STEPPED], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(proba, est.predict_action_proba(X)[:N_STEPPED], rtol=0, atol=1e-4)
    assert devices(est) == {"cuda"}


@needs_cuda
@pytest.mark.parametrize("make", [gmoe, lstm], ids=["gmoe", "lstm"])
def test_onnx_export_of_a_gpu_fit(recording, tmp_path, make):
    """The export traces a CPU copy: the file equals the estimator, which stays on the GPU."""
    ort = pytest.importorskip("onnxruntime")
    from sklearn_gmoe.export import export_onnx
    from sklearn_gmoe.preprocessing import SlidingWindows

    X, y = recording
    est = make(device="cuda").fit(X, y)
    before = est.predict(X)
    path = export_onnx(est, tmp_path / "model.onnx")
    assert devices(est) == {"cuda"}
    np.testing.assert_array_equal(est.predict(X), before)
    windows = SlidingWindows(est.input_window_).fit_transform(X.to_numpy()).astype(np.float32)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    proba, motion, *_ = session.run(None, {"frames": windows})
    np.testing.assert_allclose(in_scale(motion, est), in_scale(before, est), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(proba, est.predict_action_proba(X), rtol=0, atol=1e-4)

"""Frame-by-frame latency and memory of the online predictor, on one CPU thread (issue #5).

The paper's problem: 144 channels, 4 actions, 78 targets (66 joint angles and 12 shoe wrench
channels), horizon 25; the default GMoE (window 3, residual experts on a linear path) and, for
comparison, the paper's network (``PAPER_GMOE``, window 5, 2.21 M parameters). The networks are
trained for one epoch on a short synthetic recording: latency does not depend on the weights.

Prints, each beside its reference:

- ``OnlinePredictor.step`` (array frame; with the adapted intervals, ``adapt=True``, and the
  adapted forecasts too, ``adapt_forecast=True``, also with the linear path over 15 frames,
  ``linear_window=15``, which ``linear_window="auto"`` chose for new synthetic subjects; dict and
  Series frames; the body-weight normalization inside, ``body_mass``; the LSTM baseline): median and p99 per step, the share of the 40 ms
  budget of a 25 Hz frame (target: median <= 1 ms; the paper reports 30 ms per step, the same
  network in Keras takes about 65 ms on this machine class);
- on two real people of HAPT (six IMU channels, 13 actions; skipped without
  ``../shared/data/hapt``): the default and ``gate="network"``, both adaptations, back to back
  and paced (issue 31's budget: median <= 1.5 ms back to back, <= 4 ms paced);
- the ways it could be done without the predictor: a plain ``module_`` forward of one window
  and ``predict`` + ``predict_action_proba`` on the last 5 frames;
- the resident memory (RSS) before and after ``--steps`` steps (target: no growth);
- the ONNX export: time to export, onnxruntime latency for one window (one thread) and the
  largest difference to the estimator; on HAPT, the default exported one frame at a time
  (``form="step"``): its step in onnxruntime and its largest difference to the online
  predictor.

Wall-clock figures on a shared machine include waits for the CPU; the thread's CPU time
(``time.thread_time``) is printed beside them and is the figure that other processes disturb
least. It is the calling thread's: the linear path's older frames are computed by a worker
thread between frames (:class:`~sklearn_gmoe.steppers.GMoEStepper`), and the paced runs print
the whole process's CPU time per frame beside them.

The steps are timed back to back, with the weights warm in the caches, and also paced at 25 Hz
(one frame every 40 ms, ``--paced`` frames), as a control loop that does nothing else calls
them: between frames the caches go cold, and each step is slower.

Run: ``python benchmarks/bench_online.py`` (about 4 minutes; ``--steps 20000 --paced 100`` for a
quick run).
"""

import argparse
import os
import tempfile
import time

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from sklearn_gmoe import PAPER_GMOE, GMoERegressorClassifier, LSTMRegressorClassifier
from sklearn_gmoe.channels import PAPER_TARGETS
from sklearn_gmoe.datasets import make_recording
from sklearn_gmoe.export import export_onnx
from sklearn_gmoe.online import OnlinePredictor

BUDGET_MS = 40.0  # one frame at 25 Hz
REFERENCES = "[target <= 1 ms; paper 30 ms, Keras 65 ms]"


def rss_mib():
    """Resident set size of this process, MiB."""
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def timed(function, frames, steps, period=0.0):
    """Wall and thread-CPU milliseconds of ``function(frame)`` over ``steps`` frames (cycled),
    back to back, or with ``period`` one call every ``period`` seconds."""
    wall, cpu = np.empty(steps), np.empty(steps)
    tick = time.perf_counter()
    for t in range(steps):
        frame = frames[t % len(frames)]
        if period:
            tick += period
            time.sleep(max(0.0, tick - time.perf_counter()))
        start_cpu, start = time.thread_time(), time.perf_counter()
        function(frame)
        wall[t], cpu[t] = time.perf_counter() - start, time.thread_time() - start_cpu
    return 1e3 * wall, 1e3 * cpu


def report(name, wall, cpu, reference=""):
    median, p99 = np.median(wall), np.percentile(wall, 99)
    print(
        f"{name:<44} median {median:6.3f} ms  p99 {p99:6.3f} ms  "
        f"({100 * median / BUDGET_MS:4.1f}% of 40 ms; CPU {np.median(cpu):.3f} ms)  {reference}"
    )


def stepping(predictor, frames, steps):
    predictor.reset()
    timed(predictor.step, frames, 200)  # warm up
    return timed(predictor.step, frames, steps)


def paced(predictor, frames, steps):
    """:func:`stepping` with one frame every 40 ms, as a 25 Hz loop that does nothing else
    calls it; also the CPU time of the whole process per frame (the worker thread's included)."""
    predictor.reset()
    timed(predictor.step, frames, 50)
    start = time.process_time()
    wall, cpu = timed(predictor.step, frames, steps, period=BUDGET_MS / 1e3)
    return wall, cpu, 1e3 * (time.process_time() - start) / steps


def hapt_steps(args):
    """The default and the gate network on the six IMU channels of two real people of HAPT
    (``../shared/data/hapt``; skipped without it), fitted for one epoch, with both
    adaptations: back to back and paced at 25 Hz, beside the budget of issue 31."""
    import sys

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import people  # benchmarks/people.py: its loader of the HAPT files

    from sklearn_gmoe.datasets import stack_recordings

    sessions = people.load_sessions(people.DATA, persons=2) if os.path.isdir(people.DATA) else []
    if not sessions:
        print(f"HAPT: not found at {people.DATA}, skipped\n")
        return
    X, y, groups = stack_recordings([(X, labels) for _, _, X, labels in sessions])
    arrays = X.to_numpy()
    for name, params in (("default", {}), ('gate="network"', {"gate": "network", "gate_standardize": "fit"})):
        est = GMoERegressorClassifier(targets=people.CHANNELS, max_epochs=1, random_state=0, **params)
        est.fit(X, y, groups)
        both = OnlinePredictor(est, adapt=True, adapt_forecast=True)
        report(f"HAPT {name}, both adaptations", *stepping(both, arrays, 5000), "[budget <= 1.5 ms]")
        wall, cpu, process = paced(both, arrays, args.paced)
        report("  paced at 25 Hz", wall, cpu, f"[budget <= 4 ms; process CPU {process:.3f} ms a frame]")
        if not params:
            onnx_steps(est, arrays)
    print()


def onnx_steps(est, arrays):
    """The default exported one frame at a time (``form="step"``): onnxruntime's step on one
    thread, the file's size and the largest difference to the online predictor."""
    import onnxruntime as ort

    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        path = export_onnx(est, os.path.join(folder, "default.onnx"), form="step")
        seconds = time.perf_counter() - start
        options = ort.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = 1
        session = ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])
        size = os.path.getsize(path) / 2**20
    state = [np.zeros((1, int(session.get_modelmeta().custom_metadata_map["state_size"])))]
    frames = arrays.astype(np.float32)

    def step(frame):
        *out, state[0] = session.run(None, {"frame": frame[None], "state": state[0]})
        return out

    report("  onnxruntime step (1 thread)", *timed(step, frames, 2000))
    state[0][:] = 0.0
    online = OnlinePredictor(est)
    proba = motion = 0.0
    for frame in frames[:1000]:
        p, m, _ = step(frame)
        forecast = online.step(frame)
        proba = max(proba, np.abs(p[0] - forecast.action_proba).max())
        motion = max(motion, np.abs(m[0] - forecast.motion).max())
    print(f"  ONNX step export {seconds:.1f} s, {size:.1f} MiB; largest difference to the online "
          f"predictor over 1,000 frames: action_proba {proba:.1e}, motion {motion:.1e} (units of X)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000, help="steps of the memory run")
    parser.add_argument("--paced", type=int, default=500, help="steps of the paced runs (40 ms each)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    threadpool_limits(1)

    X, y = make_recording(duration=40.0, random_state=1)
    targets = list(PAPER_TARGETS)
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} thread; "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"
    )
    # the gate network here (the module alone, the ONNX export); the default's forest below
    gmoe = GMoERegressorClassifier(targets=targets, gate="network", max_epochs=1, random_state=0).fit(X, y)
    print(
        f"GMoE (gate=\"network\"): {gmoe.n_parameters_ / 1e6:.2f} M parameters, "
        f"{gmoe.n_features_in_} channels, {len(gmoe.classes_)} actions, {len(targets)} targets, "
        f"window {gmoe.window}, horizon {gmoe.horizon}\n"
    )
    arrays = X.to_numpy()
    series = [X.iloc[t] for t in range(200)]
    dicts = [row.to_dict() for row in series]

    # Without the predictor: the network on one window, and the estimator's public API.
    module = gmoe.module_.eval()
    windows = torch.from_numpy(gmoe.units_.to_inputs(arrays)[0])
    windows = windows.unfold(0, gmoe.input_window_, 1).transpose(1, 2).contiguous()
    with torch.inference_mode():
        report("plain module_ forward, one window", *timed(lambda w: module(w[None]), windows, 500))
    w = gmoe.window
    blocks = [X.iloc[t - w : t] for t in range(w, 200)]
    report(
        f"predict + predict_action_proba, {w} frames",
        *timed(lambda b: (gmoe.predict(b), gmoe.predict_action_proba(b)), blocks, 200),
    )

    online = OnlinePredictor(gmoe)
    report("OnlinePredictor.step, array frame", *stepping(online, arrays, 5000), REFERENCES)
    forest = GMoERegressorClassifier(targets=targets, max_epochs=1, random_state=0).fit(X, y)
    report('the default (gate="forest"), both adaptations',
           *stepping(OnlinePredictor(forest, adapt=True, adapt_forecast=True), arrays, 5000),
           "[issue 31: <= 1.5 ms]")
    adapting = OnlinePredictor(gmoe, adapt=True)
    report("OnlinePredictor(adapt=True).step, array", *stepping(adapting, arrays, 5000), REFERENCES)
    both = OnlinePredictor(gmoe, adapt=True, adapt_forecast=True)
    report("  and adapt_forecast=True", *stepping(both, arrays, 5000), REFERENCES)
    longer = GMoERegressorClassifier(targets=targets, gate="network", linear_window=15, max_epochs=1,
                                     random_state=0)
    longer.fit(X, y)
    report("GMoE(linear_window=15), both adaptations",
           *stepping(OnlinePredictor(longer, adapt=True, adapt_forecast=True), arrays, 5000),
           "[the window held-out subjects chose]")
    for name, model in (("gate=\"network\"", gmoe), ("default", forest), ("linear_window=15", longer)):
        wall, cpu, process = paced(OnlinePredictor(model, adapt=True, adapt_forecast=True), arrays,
                                   args.paced)
        report(f"  paced at 25 Hz, {name}", wall, cpu,
               f"[both adaptations; process CPU {process:.3f} ms a frame, both threads]")
    adapter = adapting.adapter
    forecast = adapting.step(arrays[0])
    truths = arrays[:, gmoe.target_indices_]
    adapter.reset()
    report("  of which AdaptiveIntervals.step",
           *timed(lambda y: adapter.step(y, forecast.motion, forecast.std), truths, 5000))
    forecaster = both.forecast_adapter
    forecaster.reset()
    report("  of which AdaptiveForecast.step", *timed(lambda y: forecaster.step(y, forecast.motion), truths, 5000))
    report("OnlinePredictor.step, dict frame", *stepping(online, dicts, 2000))
    report("OnlinePredictor.step, Series frame", *stepping(online, series, 2000))
    plain = GMoERegressorClassifier(targets=targets, uncertainty=False, max_epochs=1, random_state=0)
    plain.fit(X, y)
    report("GMoE(uncertainty=False).step, no std", *stepping(OnlinePredictor(plain), arrays, 2000))
    weighted = GMoERegressorClassifier(targets=targets, body_mass=79.0, max_epochs=1, random_state=0)
    weighted.fit(X, y)
    report("GMoE(body_mass=79).step, array frame", *stepping(OnlinePredictor(weighted), arrays, 2000))
    paper = GMoERegressorClassifier(**{**PAPER_GMOE, "max_epochs": 1}, targets=targets, random_state=0)
    paper.fit(X, y)
    report(f"PAPER_GMOE ({paper.n_parameters_ / 1e6:.2f} M).step, array frame",
           *stepping(OnlinePredictor(paper), arrays, 5000), REFERENCES)
    lstm = LSTMRegressorClassifier(targets=targets, max_epochs=1, random_state=0).fit(X, y)
    report(
        f"LSTM baseline ({lstm.n_parameters_ / 1e6:.2f} M).step, network as is",
        *stepping(OnlinePredictor(lstm), arrays, 500),
    )

    hapt_steps(args)

    # Memory and a long run.
    online.reset()
    timed(online.step, arrays, 1000)
    before = rss_mib()
    wall, cpu = timed(online.step, arrays, args.steps)
    after = rss_mib()
    report(f"OnlinePredictor.step over {args.steps:,} steps", wall, cpu, REFERENCES)
    print(
        f"{'RSS':<44} {before:.1f} MiB before, {after:.1f} MiB after {args.steps:,} steps: "
        f"{after - before:+.2f} MiB   [target: no growth]\n"
    )

    # ONNX: export, one window in onnxruntime, difference to the estimator.
    import onnxruntime as ort

    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        path = export_onnx(gmoe, os.path.join(folder, "gmoe.onnx"))
        seconds = time.perf_counter() - start
        options = ort.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = 1
        session = ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])
        size = os.path.getsize(path) / 2**20
    raw = np.stack([arrays[t - w + 1 : t + 1] for t in range(w - 1, 1000)]).astype(np.float32)
    report(
        "onnxruntime, one window (1 thread)",
        *timed(lambda w: session.run(None, {"frames": w[None]}), raw, 2000),
    )
    proba, motion, *_ = session.run(None, {"frames": raw})
    frames = X.iloc[:1000]
    print(
        f"ONNX export {seconds:.1f} s, {size:.1f} MiB; largest difference to the estimator: "
        f"action_proba {np.abs(proba - gmoe.predict_action_proba(frames)[w - 1 :]).max():.1e}, "
        f"motion {np.abs(motion - gmoe.predict(frames)[w - 1 :]).max():.1e} (units of X; "
        f"relative {np.max(np.abs(motion - gmoe.predict(frames)[w - 1 :]) / (1 + np.abs(motion))):.1e})"
    )


if __name__ == "__main__":
    main()

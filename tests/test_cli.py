"""The gmoe command: demo outputs, train/evaluate/predict round trip, one-line errors."""

import contextlib
import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import joblib
import numpy as np
import pandas as pd
import pytest

from sklearn_gmoe import GMoERegressorClassifier, load
from sklearn_gmoe.cli import main
from sklearn_gmoe.datasets import load_recording, make_recording
from sklearn_gmoe.metrics import evaluate
from sklearn_gmoe.online import OnlinePredictor
from sklearn_gmoe.replay import replay
from sklearn_gmoe.reporting import forecast

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
REAL_LOG = DATA / "lifting_2022_04_19_25hz.txt"
#: The gate network: its model file goes through the ONNX export too.
TINY = ["--gate", "network", "--gate-hidden", "8", "--expert-hidden", "4", "--horizon", "5",
        "--max-epochs", "1", "--quiet"]


def write_log(path, duration, seed):
    X, y = make_recording(duration=duration, random_state=seed)
    log = X.assign(label=y).reset_index()
    log["time"] += 1650358555.0  # epoch seconds, as the logs carry
    log.to_csv(path, sep=" ", index=False)
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("logs")
    return [write_log(folder / f"session{i}.txt", 24.0, seed=10 + i) for i in range(2)]


@pytest.fixture(scope="module")
def model_file(logs, tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "model.safetensors"
    with contextlib.redirect_stdout(io.StringIO()) as printed:
        assert main(["train", str(logs[0]), str(logs[1]), "--mass", "70", "--out", str(path),
                     *TINY]) == 0
    (path.parent / "train.out").write_text(printed.getvalue())  # what gmoe train printed
    return path


def run_error(argv, capsys):
    status = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    return status, lines


def test_demo_quick_prints_the_table_and_writes_results(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--quiet", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for row in ("GMoE ", "GMoE (paper)", "LSTM", "ridge + logistic regression", "zero velocity",
                "current action continues", "mean + class prior"):
        assert any(line.startswith(row) for line in printed.splitlines()), row
    assert "max_epochs 2 for each" in printed
    assert "Test-set scores (last 10 %), errors in SDs of the fit frames" in printed
    table = pd.read_csv(out / "results.csv", index_col="model")
    assert table.loc[["GMoE", "GMoE (paper)", "LSTM"], "max_epochs"].tolist() == [2, 2, 2]
    assert table.loc[["GMoE", "GMoE (paper)", "LSTM"], "trials"].tolist() == [2, 2, 2]
    assert np.isnan(table.loc["zero velocity", "accuracy"])
    # the printed numbers are the saved ones
    gmoe = next(line for line in printed.splitlines() if line.startswith("GMoE"))
    assert f"{table.loc['GMoE', 'mae']:.3f} ± {table.loc['GMoE', 'mae_std']:.3f}" in gmoe
    results = json.loads((out / "results.json").read_text())
    assert [r["model"] for r in results["results"]] == list(table.index)
    assert results["config"]["split"]["test"][1] == results["config"]["frames"]
    per_step = pd.read_csv(out / "per_step.csv")
    assert per_step["lookahead_s"].max() == pytest.approx(1.0)
    for name in ("fig4_training.png", "horizon.png", "fig5_snapshot_gmoe.png",
                 "fig5_snapshot_gmoe_paper.png", "fig5_snapshot_lstm.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_demo_runs_on_the_users_logs_even_without_matplotlib(logs, tmp_path, capsys,
                                                             monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    out = tmp_path / "demo"
    assert main(["demo", str(logs[0]), str(logs[1]), "--mass", "70", "--quick", "--quiet",
                 "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "no figures" in captured.err and "pip install" in captured.err
    assert not list(out.glob("*.png"))
    printed = captured.out
    assert printed.startswith("Data: session0.txt, session1.txt: 1200 frames at 25 Hz")
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["mass"] == 70.0
    assert results["config"]["split"] == {"train": [0, 840], "validation": [840, 1080],
                                          "test": [1080, 1200]}


def test_train_saves_an_estimator_that_evaluate_scores(model_file, logs, capsys):
    model = load(model_file)
    assert isinstance(model, GMoERegressorClassifier)
    assert model.body_mass == 70.0 and model.normalizer_.mass == 70.0 and model.horizon == 5
    assert len(model.target_names_) == 78
    assert main(["evaluate", str(model_file), str(logs[1])]) == 0
    printed = capsys.readouterr().out
    X, y = load_recording(logs[1])
    metrics = evaluate(model, X, y)
    row = next(line for line in printed.splitlines() if line.startswith("GMoE"))
    assert row.split()[1:4] == [f"{metrics[m]:.3f}" for m in ("total_loss", "accuracy", "mae")]
    # zero velocity in the model's unit: each target's SD over the frames given to fit
    targets = X[list(model.target_names_)].to_numpy() / model.error_scale_
    now = np.arange(model.input_window_ - 1, len(X) - model.horizon)
    later = now[:, None] + np.arange(1, model.horizon + 1)
    zero_velocity = np.abs(targets[later] - targets[now][:, None]).mean()
    row = next(line for line in printed.splitlines() if line.startswith("zero velocity"))
    assert f"{zero_velocity:.3f}" in row.split()


# The parameters TINY gives, as the estimator's parameters.
TINY_PARAMS = {"gate": "network", "gate_hidden": (8,), "expert_hidden": 4, "horizon": 5, "max_epochs": 1}


def test_train_saves_the_estimators_defaults_but_the_options_given(model_file):
    saved = load(model_file).get_params(deep=False)
    expected = GMoERegressorClassifier(body_mass=70.0).get_params(deep=False)
    # the options given, and the seed (--seed, 0 by default); the progress bar is not kept
    overridden = {**TINY_PARAMS, "random_state": 0, "callbacks": None}
    for name, value in overridden.items():
        assert saved.pop(name) == value, name
        expected.pop(name)
    assert saved.keys() == expected.keys()
    different = {name: (saved[name], expected[name]) for name in saved
                 if saved[name] != expected[name]}
    assert different == {}


def test_train_passes_only_the_options_given():
    from sklearn_gmoe.cli import _parser, _train_params

    parser = _parser()
    params = _train_params(parser.parse_args(["train", "log.txt"]))
    assert params == {"body_mass": 79.0, "random_state": 0}
    model = GMoERegressorClassifier(**params)
    assert model.get_params(deep=False) == GMoERegressorClassifier(
        body_mass=79.0, random_state=0).get_params(deep=False)
    params = _train_params(parser.parse_args(["train", "log.txt", "--window", "4", "--seed", "3",
                                              "--gate-hidden", "16,8", "--mass", "60"]))
    assert params == {"body_mass": 60.0, "random_state": 3, "window": 4, "gate_hidden": (16, 8)}


def test_train_help_shows_the_estimators_defaults(capsys):
    from sklearn_gmoe.cli import TRAIN_DEFAULTS

    defaults = GMoERegressorClassifier().get_params()
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name in TRAIN_DEFAULTS:
        value = defaults[name]
        shown = ",".join(map(str, value)) if isinstance(value, tuple) else str(value)
        option = "--" + name.replace("_", "-")
        help_text = text.split(f"{option} ")[-1].split(" --")[0]  # its line, not the usage
        assert f"(default: the estimator's, {shown})" in help_text, option
    assert "random_state" in text.split("--seed SEED")[-1].split(" --")[0]


def test_train_prints_what_it_trained_and_the_epoch_kept(model_file):
    printed = (model_file.parent / "train.out").read_text()
    model = load(model_file)
    # two logs: the linear path's window is chosen leaving out each log, and said when longer
    linear = f" (linear path {model.linear_window_})" if model.linear_window_ != model.window else ""
    assert f"window {model.window}{linear}, horizon {model.horizon}:" in printed
    best = model.best_epoch()
    row = model.history_[best - 1]
    kept = next(line for line in printed.splitlines() if line.startswith("Kept epoch"))
    # two logs: the second one is held out (validation="auto"), not the last 20 % of the frames
    assert kept.startswith(f"Kept epoch {best}, the best MAE on the validation part "
                           f"(the last recording, held out whole)")
    assert f"MAE {row['valid_mae']:.3f}" in kept and f"total loss {row['valid_loss']:.3f}" in kept
    assert "absolute error (MAE)" in kept  # the loss the default trains on, not evaluate's MSE


def test_evaluate_help_says_what_model_files_are(capsys):
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "safetensors" in text and "runs no code" in text
    # pickles are only the files ending in a pickle's extension, as _load_model reads them
    from sklearn_gmoe.cli import _PICKLES

    sentence = next(part for part in text.split(". ") if "pickle" in part)
    assert all(ext in sentence for ext in _PICKLES)
    assert "b2 x MSE" in text  # evaluate's total loss, whatever the training loss


FIXED_COLUMNS = ["time", "elapsed_s", "step", "action", "probability"]


def logged_times(path):
    """The time column of a log, as written (epoch seconds)."""
    return pd.read_csv(path, sep=" ", usecols=["time"], dtype={"time": str})["time"].to_numpy()


def test_predict_writes_the_forecast_in_log_units(model_file, logs, tmp_path):
    out = tmp_path / "predictions.csv"
    assert main(["predict", str(model_file), str(logs[0]), "--out", str(out), "--steps", "all",
                 "--quiet"]) == 0
    table = pd.read_csv(out, dtype={"time": str})
    X, _ = load_recording(logs[0])
    assert len(table) == len(X) * 5
    assert list(table.columns[:5]) == FIXED_COLUMNS
    expected = forecast(load(model_file), X)
    at = table[(table["step"] == 2)]
    # the log's own time (epoch seconds, to the microsecond), and the time from its start
    logged = logged_times(logs[0]).astype(float)
    np.testing.assert_allclose(at["time"].astype(float), logged, rtol=0, atol=1e-6)
    np.testing.assert_allclose(at["elapsed_s"], X.index, rtol=0, atol=1e-6)
    np.testing.assert_allclose(at["elapsed_s"], logged - logged[0], rtol=0, atol=1e-6)
    k = list(expected.targets).index("l_shoe_fz")
    np.testing.assert_allclose(at["l_shoe_fz"], expected.motion[:, 1, k], rtol=1e-5)
    assert at["l_shoe_fz"].mean() > 100  # newtons, not body weights


def test_predict_writes_a_few_steps_by_default(model_file, logs, tmp_path):
    X, _ = load_recording(logs[0])
    horizon = load(model_file).horizon
    paths = {}
    for name, extra in (("default", []), ("all", ["--steps", "all"]), ("ALL", ["--steps", "ALL"])):
        paths[name] = tmp_path / f"{name}.csv"
        assert main(["predict", str(model_file), str(logs[0]), "--out", str(paths[name]), *extra,
                     "--quiet"]) == 0
    table, full = pd.read_csv(paths["default"]), pd.read_csv(paths["all"])
    # the documented default: step 1, every 5th step and the last
    steps = sorted({1, *range(5, horizon + 1, 5), horizon})
    assert len(steps) < horizon
    assert list(table["step"][: len(steps)]) == steps and len(table) == len(X) * len(steps)
    pd.testing.assert_frame_equal(table, full[full["step"].isin(steps)].reset_index(drop=True))
    assert list(full["step"][:horizon]) == list(range(1, horizon + 1))
    assert paths["ALL"].read_bytes() == paths["all"].read_bytes()
    assert os.path.getsize(paths["default"]) < os.path.getsize(paths["all"]) * len(steps) / horizon * 1.1


def test_predict_help_describes_every_column_it_writes(model_file, logs, tmp_path, capsys):
    from sklearn_gmoe.cli import PREDICT_COLUMNS

    out = tmp_path / "p.csv"
    assert main(["predict", str(model_file), str(logs[0]), "--out", str(out), "--steps", "1",
                 "--std", "--quiet"]) == 0
    columns = list(pd.read_csv(out, nrows=1).columns)
    described = [line.split()[0] for line in PREDICT_COLUMNS.splitlines() if line.startswith("  ")
                 and not line.startswith("   ")]
    channels = list(load(model_file).target_names_)
    assert columns == [*described[:5], *channels, *[f"{c}_std" for c in channels]]
    assert described[5:] == ["<channel>", "<channel>_std"]
    with pytest.raises(SystemExit):
        main(["predict", "--help"])
    assert "elapsed_s" in capsys.readouterr().out


@pytest.mark.parametrize("bar", [True, False])
def test_predict_reports_each_stage_and_the_size_written(model_file, logs, tmp_path, capsys,
                                                         monkeypatch, bar):
    if bar:  # a terminal, where tqdm draws its bar
        pytest.importorskip("tqdm")
        monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    out = tmp_path / "p.csv"
    capsys.readouterr()
    assert main(["predict", str(model_file), str(logs[0]), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out == ""  # progress on stderr only
    stages = ["loading the model", "reading the log", "forecasting 600 frames x 2 steps",
              "writing 1200 rows"]
    positions = [captured.err.find(stage) for stage in stages]
    assert -1 not in positions and positions == sorted(positions)
    if bar:
        assert "[3/4] forecasting" in captured.err and "[4/4] writing" in captured.err
    else:  # a line as each stage starts
        lines = captured.err.splitlines()
        assert [line.split(" ...")[0] for line in lines[:4]] == [
            f"gmoe: loading the model {model_file}", f"gmoe: reading the log {logs[0]}",
            "gmoe: forecasting 600 frames x 2 steps", f"gmoe: writing 1200 rows to {out}"]
    last = captured.err.strip().splitlines()[-1]
    X, _ = load_recording(logs[0])
    assert last.startswith(f"Wrote {2 * len(X)} rows ({len(X)} frames x 2 steps: 1,5;")
    written = re.fullmatch(rf".* to {re.escape(str(out))} \(([0-9.]+) (kB|MB)\)", last)
    factor = {"kB": 1e3, "MB": 1e6}[written.group(2)]
    assert abs(float(written.group(1)) * factor - os.path.getsize(out)) <= 0.05 * factor
    assert main(["predict", str(model_file), str(logs[0]), "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_the_trained_model_forecasts_newtons_on_every_path(model_file, logs, tmp_path):
    model = load(model_file)
    X, _ = load_recording(logs[0])
    k = list(model.target_names_).index("l_shoe_fz")
    batch = model.predict(X)[..., k]  # (frames, horizon)
    measured = np.median(X["l_shoe_fz"])
    assert measured > 100 and abs(np.median(batch) - measured) < 0.5 * measured
    out = tmp_path / "p.csv"
    assert main(["predict", str(model_file), str(logs[0]), "--out", str(out), "--quiet"]) == 0
    table = pd.read_csv(out)
    np.testing.assert_allclose(table.loc[table["step"] == 1, "l_shoe_fz"], batch[:, 0], rtol=1e-5)
    online = OnlinePredictor(model)
    stepped = np.array([online.step(X.iloc[t]).motion[:, k] for t in range(30)])
    np.testing.assert_allclose(stepped, batch[:30], rtol=1e-5, atol=1e-3)
    pytest.importorskip("onnxruntime")
    import onnxruntime as ort

    from sklearn_gmoe.export import export_onnx

    session = ort.InferenceSession(export_onnx(model, tmp_path / "m.onnx"),
                                   providers=["CPUExecutionProvider"])
    frames = X[list(model.feature_names_in_)].to_numpy(np.float32)
    first = model.input_window_ - 1  # the first frame with a whole window behind it
    windows = np.stack([frames[t - first : t + 1] for t in range(first, first + 30)])
    _, motion, std = session.run(None, {"frames": windows})
    np.testing.assert_allclose(motion[..., k], batch[first : first + 30], rtol=1e-4, atol=1e-2)
    batch_std = model.predict(X, return_std=True)[1][first : first + 30, :, k]
    np.testing.assert_allclose(std[..., k], batch_std, rtol=1e-4, atol=1e-2)
    assert np.median(batch_std) > 1  # newtons too


@pytest.mark.skipif(not REAL_LOG.exists(), reason="the shared real logs are not here")
def test_train_and_evaluate_on_a_real_log(tmp_path, capsys):
    path = tmp_path / "real.joblib"
    assert main(["train", str(REAL_LOG), "--out", str(path), *TINY]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(path), str(REAL_LOG)]) == 0
    printed = capsys.readouterr().out
    # the printed scores are evaluate's, on the log's gap-free segments
    X, y, segments = load_recording(REAL_LOG, return_segments=True)
    metrics = evaluate(joblib.load(path), X, y, groups=segments.to_numpy())
    row = next(line for line in printed.splitlines() if line.startswith("GMoE"))
    assert row.split()[1:4] == [f"{metrics[m]:.3f}" for m in ("total_loss", "accuracy", "mae")]


def test_replay_streams_a_log(model_file, logs, capsys):
    assert main(["replay", str(model_file), str(logs[0]), "--rate", "0", "--quiet"]) == 0
    printed = capsys.readouterr().out.splitlines()
    # what replay prints for the log's frames and labels, but the measured step times
    X, y = load_recording(logs[0])
    expected = io.StringIO()
    replay(load(model_file), X, y, rate=None, file=expected)
    expected = expected.getvalue().splitlines()
    assert printed[0] == ("Replaying 600 frames (24.0 s) through GMoERegressorClassifier, at full "
                          "speed.")
    assert printed[:3] == expected[:3] and len(printed) == len(expected)
    rows = list(zip(printed[3:-2], expected[3:-2]))
    for got, want in rows[:-1]:  # time, next action, probability, measured label
        assert got.split()[:4] == want.split()[:4]
    assert rows[-1][0].split()[:3] == rows[-1][1].split()[:3]  # the last frame: no next label
    assert printed[-2].startswith("600 steps: median")
    assert printed[-1] == expected[-1]  # the share of right next actions
    assert printed[-1].startswith("The predicted next action was the measured one at")


def test_replay_adapts_when_asked(model_file, logs, capsys):
    argv = ["replay", str(model_file), str(logs[1]), "--rate", "0", "--quiet"]
    assert main([*argv, "--adapt", "--adapt-forecast"]) == 0
    printed = capsys.readouterr().out.splitlines()
    # the summary of replay with both adaptations: interval coverage, then the forecast gains
    X, y = load_recording(logs[1])
    expected = io.StringIO()
    replay(load(model_file), X, y, rate=None, file=expected, adapt=True, adapt_forecast=True)
    assert printed[-2:] == expected.getvalue().splitlines()[-2:]
    assert printed[-2].startswith("The adapted 90% intervals held")
    assert printed[-1].startswith("The forecast changes from the last frame ended scaled")
    assert main(argv) == 0  # without the options, neither line
    assert not any(line.startswith(("The adapted", "The forecast changes"))
                   for line in capsys.readouterr().out.splitlines())


def test_missing_files_are_one_line_errors(model_file, logs, capsys, tmp_path):
    for argv in (["evaluate", str(tmp_path / "none.joblib"), str(logs[0])],
                 ["evaluate", str(model_file), str(tmp_path / "none.txt")],
                 ["train", str(tmp_path / "none.txt"), "--quiet"],
                 ["demo", str(tmp_path / "none.txt"), "--quiet"]):
        status, lines = run_error(argv, capsys)
        assert status == 2
        assert len(lines) == 1 and "no such file" in lines[0], argv


def test_bad_model_files_are_one_line_errors(logs, capsys, tmp_path):
    text = tmp_path / "text.joblib"
    text.write_text("not a model\n")
    other = tmp_path / "other.joblib"
    joblib.dump({"weights": [1, 2]}, other)
    fake = tmp_path / "fake.safetensors"
    fake.write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ")
    for path, message in ((text, "not a model file"), (other, "holds a dict"),
                          (fake, "not a sklearn-gmoe model file")):
        status, lines = run_error(["predict", str(path), str(logs[0]), "--quiet"], capsys)
        assert status == 2 and len(lines) == 1 and message in lines[0]


def test_bad_logs_are_one_line_errors(model_file, capsys, tmp_path):
    commas = tmp_path / "commas.csv"
    pd.DataFrame({"a": [1, 2], "b": [3, 4]}).to_csv(commas, index=False)
    status, lines = run_error(["evaluate", str(model_file), str(commas)], capsys)
    assert status == 2 and len(lines) == 1 and "missing required column" in lines[0]
    unlabelled = tmp_path / "unlabelled.txt"
    X, _ = make_recording(duration=4.0, random_state=0)
    X.reset_index().to_csv(unlabelled, sep=" ", index=False)
    status, lines = run_error(["train", str(unlabelled), "--quiet"], capsys)
    assert status == 2 and len(lines) == 1 and "label" in lines[0]


def test_bad_arguments_exit_with_status_2(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["demo", "--trials", "0"])
    assert exit_info.value.code == 2
    assert "at least 1" in capsys.readouterr().err


def test_python_dash_m_runs_the_command():
    done = subprocess.run([sys.executable, "-m", "sklearn_gmoe", "--help"], capture_output=True,
                          text=True, env={**os.environ, "COLUMNS": "100"}, timeout=120)
    assert done.returncode == 0
    for command in ("demo", "train", "evaluate", "predict", "replay"):
        assert command in done.stdout


def test_interrupted_training_leaves_an_existing_model_file_alone(logs, tmp_path, capsys, monkeypatch):
    from skorch import NeuralNet

    out = tmp_path / "model.safetensors"
    out.write_bytes(b"the model of yesterday")
    calls = []

    def interrupted_epoch(self, *args, **kwargs):
        calls.append(1)
        raise KeyboardInterrupt

    monkeypatch.setattr(NeuralNet, "run_single_epoch", interrupted_epoch)
    status, lines = run_error(["train", str(logs[0]), "--mass", "70", "--out", str(out), *TINY], capsys)
    assert calls and status == 130
    assert len(lines) == 1 and "not written" in lines[0] and "Traceback" not in lines[0]
    assert out.read_bytes() == b"the model of yesterday"
    assert [p.name for p in tmp_path.iterdir()] == ["model.safetensors"]  # no temporary file left


@pytest.mark.parametrize("command", ["train", "predict"])
def test_an_output_in_a_missing_folder_fails_before_any_work(model_file, logs, tmp_path, capsys, command):
    out = tmp_path / "no-such-folder" / "file"
    argv = (["train", str(logs[0]), "--mass", "70", *TINY] if command == "train"
            else ["predict", str(model_file), str(logs[0]), "--quiet"])
    status, lines = run_error([*argv, "--out", str(out)], capsys)
    assert status == 2 and len(lines) == 1 and "does not exist" in lines[0]


def test_predict_writes_only_the_steps_asked_for(model_file, logs, tmp_path):
    out = tmp_path / "few.csv"
    assert main(["predict", str(model_file), str(logs[0]), "--out", str(out), "--steps", "5,1", "--quiet"]) == 0
    table = pd.read_csv(out)
    X, _ = load_recording(logs[0])
    assert len(table) == 2 * len(X) and list(table["step"][:2]) == [5, 1]
    full = forecast(load(model_file), X)
    k = list(full.targets).index("l_shoe_fz")
    np.testing.assert_allclose(table[table["step"] == 5]["l_shoe_fz"], full.motion[:, 4, k], rtol=1e-5)


def test_predict_writes_the_std_when_asked(model_file, logs, tmp_path):
    out = tmp_path / "std.csv"
    assert main(["predict", str(model_file), str(logs[0]), "--out", str(out), "--steps", "2",
                 "--std", "--quiet"]) == 0
    table = pd.read_csv(out)
    X, _ = load_recording(logs[0])
    model = load(model_file)
    _, std = model.predict(X, steps=[2], targets=["l_shoe_fz"], return_std=True)
    np.testing.assert_allclose(table["l_shoe_fz_std"], std[:, 0, 0], rtol=1e-5)
    assert table.shape[1] == 5 + 2 * len(model.target_names_)


def test_predict_steps_beyond_the_horizon_are_a_one_line_error(model_file, logs, tmp_path, capsys):
    status, lines = run_error(["predict", str(model_file), str(logs[0]), "--out", str(tmp_path / "p.csv"),
                               "--steps", "6", "--quiet"], capsys)
    assert status == 2 and len(lines) == 1 and "steps must be horizon steps from 1 to 5" in lines[0]


def test_predict_writes_parquet(model_file, logs, tmp_path):
    pytest.importorskip("pyarrow")
    out = tmp_path / "p.parquet"
    assert main(["predict", str(model_file), str(logs[0]), "--out", str(out), "--steps", "1", "--quiet"]) == 0
    table = pd.read_parquet(out)
    X, _ = load_recording(logs[0])
    assert len(table) == len(X) and list(table.columns[:5]) == FIXED_COLUMNS
    # the times in full precision, as floats
    np.testing.assert_allclose(table["time"], logged_times(logs[0]).astype(float), rtol=0, atol=1e-6)
    np.testing.assert_allclose(table["elapsed_s"], X.index, rtol=0, atol=1e-9)
    # the forecasts in float32, the network's precision
    assert table["l_shoe_fz"].dtype == np.float32 and table["time"].dtype == np.float64
    expected = forecast(load(model_file), X, steps=[1])
    k = list(expected.targets).index("l_shoe_fz")
    np.testing.assert_allclose(table["l_shoe_fz"], expected.motion[:, 0, k], rtol=1e-6)
    np.testing.assert_allclose(table["probability"], expected.proba[:, 0].max(-1), rtol=1e-6)


def test_predict_to_parquet_without_pyarrow_fails_before_any_work(model_file, logs, tmp_path,
                                                                   capsys, monkeypatch):
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *args: None if name in (
        "pyarrow", "fastparquet") else find_spec(name, *args))
    out = tmp_path / "p.parquet"
    status, lines = run_error(["predict", str(model_file), str(logs[0]), "--out", str(out)], capsys)
    # one line: no stage started
    assert status == 2 and len(lines) == 1 and "writing Parquet needs pyarrow" in lines[0]
    assert not out.exists()


def test_every_command_runs_on_the_threads_asked_for(tmp_path, capsys):
    import torch

    from sklearn_gmoe.cli import THREADS

    missing = str(tmp_path / "missing.safetensors")
    try:
        torch.set_num_threads(2)
        assert main(["evaluate", missing, "log.txt"]) == 2  # a one-line error, after the setting
        assert torch.get_num_threads() == THREADS == 1
        assert main(["predict", "--threads", "2", missing, "log.txt"]) == 2
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(1)
    assert "missing.safetensors" in capsys.readouterr().err


def test_predict_steps_count_from_one(capsys):
    for steps in ("0", "1,0,5"):
        with pytest.raises(SystemExit) as exit_info:
            main(["predict", "model.safetensors", "log.txt", "--steps", steps])
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert "horizon steps count from 1 (the next frame) to the model's horizon, got 0" in err
        assert "whole numbers" not in err


def test_a_log_with_a_gap_is_warned_of_in_the_commands_terms(model_file, logs, tmp_path, capsys):
    log = pd.read_csv(logs[0], sep=" ", dtype={"label": str}, keep_default_na=False)
    gap = tmp_path / "gap.txt"
    log.drop(index=range(200, 250)).to_csv(gap, sep=" ", index=False)  # 2 s missing
    assert main(["predict", str(model_file), str(gap), "--out", str(tmp_path / "p.csv"),
                 "--steps", "1", "--quiet"]) == 0
    warned = [line for line in capsys.readouterr().err.splitlines() if "gap" in line]
    assert len(warned) == 1 and warned[0].startswith(f"gmoe: warning: {gap}: 1 gap(s) in time")
    assert "gmoe takes each of the 2 gap-free parts of the log as a recording of its own" in warned[0]
    assert "return_segments" not in warned[0]
    assert main(["replay", str(model_file), str(gap), "--rate", "0", "--quiet"]) == 0
    warned = [line for line in capsys.readouterr().err.splitlines() if "gap" in line]
    assert len(warned) == 1 and "return_segments" not in warned[0]
    assert "gmoe replay streams the frames on both sides of a gap as one recording" in warned[0]


def test_scores_say_their_units(model_file, logs, capsys):
    kept = next(line for line in (model_file.parent / "train.out").read_text().splitlines()
                if line.startswith("Kept epoch"))
    assert re.search(r"MAE \d\.\d{3} \(training units\)", kept)
    assert main(["evaluate", str(model_file), str(logs[1])]) == 0
    assert "errors in SDs of the fit frames:" in capsys.readouterr().out.splitlines()[0]
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    assert "errors in SDs of the fit frames" in " ".join(capsys.readouterr().out.split())

"""The ``gmoe`` command: the paper's experiment, and training and using a model on your logs.

::

    gmoe demo [LOG ...] [--trials N] [--max-epochs N] [--paper] [--quick] [--out DIR]
    gmoe train LOG [LOG ...] [--mass KG] [--window N] [--horizon N] [--out model.safetensors]
    gmoe evaluate MODEL LOG [LOG ...]
    gmoe predict MODEL LOG [--out predictions.csv] [--steps 1,5,10,15,20,25|all] [--std]
    gmoe replay MODEL LOG [--rate 25] [--adapt] [--adapt-forecast]

Logs are the paper's format (see :func:`sklearn_gmoe.datasets.load_recording`). Errors in the
input (a missing file, a log in another format, a file that is not a model) print one line
and exit with status 2.
"""

import argparse
import json
import os
import sys
import time
import warnings

__all__ = ["main"]

DEMO_TRIALS = 1
DEMO_MAX_EPOCHS = 4
PAPER_TRIALS = 10
PAPER_MAX_EPOCHS = 40

#: The tiny networks and short recording of ``gmoe demo --quick`` (a smoke test, seconds).
QUICK = {
    "duration": 48.0,
    "trials": 2,
    "max_epochs": 2,
    "GMoE": {"gate_hidden": (32,), "expert_hidden": 8},
    "LSTM": {"action_hidden": (16, 8), "motion_hidden": (16, 8)},
}


#: ``GMoERegressorClassifier``'s defaults of the parameters ``gmoe train`` has an option for,
#: as its help shows them (the estimator's module imports torch, which ``--help`` does not wait
#: for; the tests check them against the estimator). An option not given is not passed.
TRAIN_DEFAULTS = {
    "gate": "forest",
    "window": 3,
    "horizon": 25,
    "gate_hidden": (1024, 512),
    "expert_hidden": 78,
    "max_epochs": 40,
}


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


# ---------------------------------------------------------------------------------- helpers
def _check_out(path):
    """Fail before any work when the output file's folder does not exist."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise UsageError(f"{path}: the folder {folder} does not exist")


def _write_atomically(path, write):
    """``write(temporary_path)``, then the temporary file replaces ``path``: an existing file
    is never left half-written, whatever interrupts the writing."""
    temporary = os.path.join(os.path.dirname(os.path.abspath(path)),
                             f".{os.path.basename(path)}.{os.getpid()}.tmp")
    try:
        write(temporary)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # as a file opened for writing would be
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)


def _say(args, *text):
    if not args.quiet:
        print(*text, file=sys.stderr)


def _check_file(path):
    if not os.path.exists(path):
        raise UsageError(f"{path}: no such file")
    if os.path.isdir(path):
        raise UsageError(f"{path}: is a directory, not a file")


def _load_logs(paths, *, labels, split=True):
    """Stack the logs: (X, y or None, groups); each log and each gap-free segment is a group.
    A log's gaps are warned of in the command's terms, not with load_recording's advice to
    Python users (``split``: whether the command takes the groups; ``gmoe replay`` streams
    every frame as one recording)."""
    import numpy as np

    from .datasets import RecordingGapWarning, load_recording, stack_recordings

    logs, segments = [], []
    for path in paths:
        _check_file(path)
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")  # every warning of each log, said again below
                X, y, segment = load_recording(path, return_segments=True)
        except (ValueError, UnicodeDecodeError) as error:
            raise UsageError(str(error) if path in str(error) else f"{path}: {error}") from None
        for warning in caught:
            message = warning.message
            if isinstance(message, RecordingGapWarning):
                message = _gap_warning(path, message.gaps, split)
            warnings.warn(message, stacklevel=2)
        if labels and y is None:
            raise UsageError(f"{path}: the log has no 'label' column; this command needs the "
                             f"action of every frame")
        logs.append((X, y))
        segments.append(segment.to_numpy())
    X, y, log = stack_recordings(logs)  # the logs' channels are the same: load_recording's
    return X, y, log * 1_000_000 + np.concatenate(segments)


def _gap_warning(path, gaps, split):
    """The warning of a log with ``gaps`` ((start, end) seconds), in the command's terms."""
    from .datasets import RecordingGapWarning

    start, end = max(gaps, key=lambda gap: gap[1] - gap[0])
    found = (f"{path}: {len(gaps)} gap(s) in time, the longest {end - start:.3f} s (from "
             f"{start:.3f} s to {end:.3f} s after the first frame)")
    if split:
        advice = (f"gmoe takes each of the {len(gaps) + 1} gap-free parts of the log as a "
                  f"recording of its own, so that no window or forecast crosses a gap.")
    else:
        advice = ("gmoe replay streams the frames on both sides of a gap as one recording, as a "
                  "live model would get them (the other commands split the log at its gaps).")
    return RecordingGapWarning(f"{found}: {advice}", gaps)


# Model files by these extensions are joblib pickles: loading one runs the code it holds.
_PICKLES = (".joblib", ".pkl", ".pickle")


def _is_pickle(path):
    return os.fspath(path).lower().endswith(_PICKLES)


def _load_model(path):
    _check_file(path)
    from .preprocessing import split_pipeline

    if _is_pickle(path):
        import joblib

        try:
            model = joblib.load(path)
        except Exception as error:  # a pickle can fail in many ways; none is the user's fault here
            raise UsageError(f"{path}: not a model file written by 'gmoe train' "
                             f"({type(error).__name__})") from None
    else:
        from .persistence import load

        try:
            model = load(path)
        except ValueError as error:
            raise UsageError(str(error)) from None
    try:
        _, estimator = split_pipeline(model, fitted=False)
    except TypeError:
        raise UsageError(f"{path}: holds a {type(model).__name__}, not a model written by "
                         f"'gmoe train'") from None
    if not hasattr(estimator, "module_"):
        raise UsageError(f"{path}: the model in it was never fitted")
    return model


#: torch threads of every command: one thread holds up on a busy machine, more do not.
THREADS = 1


def _threads(args):
    import torch

    torch.set_num_threads(args.threads)


def _positive_int(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1, got {value}")
    return value


def _whole_numbers(text):
    """The whole numbers of ``text``, separated by commas, or None."""
    try:
        return tuple(int(part) for part in text.split(","))
    except ValueError:
        return None


def _int_list(text):
    values = _whole_numbers(text)
    if values is None:
        raise argparse.ArgumentTypeError(f"expected whole numbers separated by commas, got {text!r}")
    if min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected whole numbers of at least 1, got {text!r}")
    return values


def _positive_float(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


# ---------------------------------------------------------------------------------- demo
def _demo(args):
    from .estimator import PAPER_GMOE, GMoERegressorClassifier, LSTMRegressorClassifier
    from .experiment import PAPER_TABLE, run_experiment
    from .reporting import format_table

    trials = args.trials or (PAPER_TRIALS if args.paper else QUICK["trials"] if args.quick
                             else DEMO_TRIALS)
    max_epochs = args.max_epochs or (PAPER_MAX_EPOCHS if args.paper else QUICK["max_epochs"]
                                     if args.quick else DEMO_MAX_EPOCHS)
    tiny = QUICK if args.quick else {"GMoE": {}, "LSTM": {}}
    networks = {"GMoE": GMoERegressorClassifier(**tiny["GMoE"]),
                "GMoE (paper)": GMoERegressorClassifier(**{**PAPER_GMOE, **tiny["GMoE"]}),
                "LSTM": LSTMRegressorClassifier(**tiny["LSTM"])}
    if args.logs:
        X, y, groups = _load_logs(args.logs, labels=True)
        source = ", ".join(os.path.basename(p) for p in args.logs)
        mass = args.mass
    else:
        from .datasets import make_recording

        duration = QUICK["duration"] if args.quick else 480.0
        X, y = make_recording(duration=duration, random_state=args.seed)
        groups = None
        source = f"the embedded recording (make_recording, {duration:g} s, seed {args.seed})"
        mass = 79.0
    os.makedirs(args.out, exist_ok=True)
    start = time.perf_counter()
    try:
        result = run_experiment(X, y, groups=groups, mass=mass, trials=trials, networks=networks,
                                max_epochs=max_epochs, random_state=args.seed,
                                progress=not args.quiet)
    except ValueError as error:
        raise UsageError(str(error)) from None
    config = result.config
    split = config["split"]
    cap = "the paper's protocol" if max_epochs >= PAPER_MAX_EPOCHS else (
        f"capped to fit the time budget; the paper trains up to {PAPER_MAX_EPOCHS}: --paper")
    lines = [
        f"Data: {source}: {config['frames']} frames at {config['fs']:.3g} Hz, "
        f"{len(config['actions'])} actions ({', '.join(config['actions'])}), "
        f"{config['n_targets']} forecast channels, window {config['window']} for the references "
        f"(each network its own), "
        f"horizon {config['horizon']} ({config['horizon'] / config['fs']:.2f} s), "
        f"b1 {config['b1']:g}, b2 {config['b2']:g}.",
        f"Split in time: train frames {split['train'][0]}-{split['train'][1] - 1}, validation "
        f"(early stopping) {split['validation'][0]}-{split['validation'][1] - 1}, test "
        f"{split['test'][0]}-{split['test'][1] - 1} (70/20/10).",
        (f"Networks: {trials} trials (seeds {config['seeds'][0]}-{config['seeds'][-1]}), "
         if trials > 1 else f"Networks: one trial (seed {config['seeds'][0]}; --trials for more), ")
        + f"max_epochs {max_epochs} for each ({cap}), early stopping patience 5."
        + (" QUICK: tiny networks, a smoke test, not results." if args.quick else ""),
        "Test-set scores (last 10 %), errors in SDs of the fit frames"
        + ("; mean ± std over trials " if trials > 1 else " ")
        + "(references: computed once, they do not depend on the seed):",
        "",
        format_table(result.table),
        "",
        "Notes: total loss = b1 x cross-entropy + b2 x MSE, whatever error each network trains "
        "on; '—': the model does not predict that; epochs: mean epochs run / cap; fit time: "
        "wall seconds per fit.",
        "  GMoE: the package's default (an extra-trees gate on 10 s of recording-standardized "
        "frames, corrected by the gate network; residual experts on a ridge linear path, "
        "window 3); "
        "GMoE (paper): sklearn_gmoe.PAPER_GMOE, the paper's network and training.",
        "  ridge + logistic regression: linear models on the flattened window (ridge for the "
        "motion, one logistic regression per horizon step for the actions; "
        f"{result.config['reference_choice']}).",
        "  zero velocity: the last frame of the window repeated over the horizon.",
        "  current action continues: reads the current label, which the networks never see.",
        "  mean + class prior: training-frame means and action frequencies, whatever the input.",
        "Paper's Table I (real data, 10 trials; its total loss also includes l1/l2 penalties, "
        "so compare accuracy and MAE):",
        "\n".join("  " + line for line in format_table(PAPER_TABLE).splitlines()),
    ]
    text = "\n".join(line for line in lines if line is not None)
    print(text)

    table = result.table
    table.to_csv(os.path.join(args.out, "results.csv"))
    result.trials.to_csv(os.path.join(args.out, "trials.csv"), index=False)
    result.per_step.to_csv(os.path.join(args.out, "per_step.csv"), index=False)
    result.history.to_csv(os.path.join(args.out, "history.csv"), index=False)
    with open(os.path.join(args.out, "results.json"), "w") as handle:
        records = json.loads(table.reset_index().to_json(orient="records"))
        json.dump({"config": config, "source": source, "results": records,
                   "paper_table_1": json.loads(PAPER_TABLE.reset_index().to_json(orient="records"))},
                  handle, indent=2, default=str)
    with open(os.path.join(args.out, "results.txt"), "w") as handle:
        handle.write(text + "\n")
    try:
        figures = _demo_figures(args, result, X, y, groups)
    except ImportError as error:  # matplotlib is optional: the table and CSVs are written
        print(f"gmoe: warning: no figures: {error}", file=sys.stderr)
        figures = []
    wall = time.perf_counter() - start
    written = ["results.csv", "results.json", "results.txt", "trials.csv", "per_step.csv",
               "history.csv", *figures]
    _say(args, f"\nWrote {args.out}/: {', '.join(written)} ({wall:.0f} s)")
    return 0


def _demo_figures(args, result, X, y, groups):
    try:
        import matplotlib
    except ImportError:
        raise ImportError("matplotlib is not installed (pip install 'sklearn-gmoe[plots]')") from None

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plotting import plot_history, plot_horizon, plot_snapshot
    from .uncertainty import has_spread

    written = []

    def save(fig, name):
        fig.savefig(os.path.join(args.out, name), dpi=110)
        plt.close(fig)
        written.append(name)

    save(plot_history(result.histories), "fig4_training.png")
    save(plot_horizon(result.per_step, title="Test set, per horizon step (look-ahead)"),
         "horizon.png")
    test = result.splits[2]
    X_test, y_test = X.iloc[test], y.iloc[test] if hasattr(y, "iloc") else y[test]
    g_test = None if groups is None else groups[test]
    for name, model in result.models.items():
        band = "; band: its 90 % interval" if has_spread(model) else ""
        title = (f"{name} (seed {result.config['seeds'][0]}) on the test part. Lines up to t: "
                 f"estimated at each frame; circles: forecast at t{band}; strip: annotated action")
        save(plot_snapshot(model, X_test, y_test, groups=g_test, title=title),
             f"fig5_snapshot_{name.lower().replace(' (', '_').rstrip(')')}.png")
    return written


# ---------------------------------------------------------------------------------- train
def _train_params(args):
    """The estimator's parameters ``gmoe train`` sets: ``body_mass``, ``random_state`` and the
    options given; every other parameter is ``GMoERegressorClassifier``'s default."""
    given = {name: getattr(args, name) for name in TRAIN_DEFAULTS
             if getattr(args, name, None) is not None}
    return {"body_mass": args.mass, "random_state": args.seed, **given}


def _train(args):
    from .estimator import GMoERegressorClassifier
    from .plotting import MOTION_ERROR_NAMES
    from .progress import EpochProgress

    _check_out(args.out)
    X, y, groups = _load_logs(args.logs, labels=True)
    callbacks = None if args.quiet else [("progress", EpochProgress("training", leave=True))]
    model = estimator = GMoERegressorClassifier(**_train_params(args), callbacks=callbacks)
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Training interrupted")  # said below
            model.fit(X, y, groups=groups)
    except ValueError as error:
        raise UsageError(str(error)) from None
    fit_time = time.perf_counter() - start
    history = estimator.history_
    if estimator.interrupted_:
        print(f"gmoe: interrupted after {len(history)} complete epoch(s): training did not finish, "
              f"{args.out} not written", file=sys.stderr)
        return 130
    if callbacks:
        estimator.set_params(callbacks=None)  # the saved model keeps no progress bar
    if _is_pickle(args.out):
        import joblib

        _write_atomically(args.out, lambda path: joblib.dump(model, path))
    else:
        from .persistence import save

        _write_atomically(args.out, lambda path: save(model, path))
    window = f"window {estimator.window}"
    if estimator.input_window_ != estimator.window:  # the linear path's, chosen by the logs
        window += f" (linear path {estimator.linear_window_})"
    print(f"Trained GMoE on {len(X)} frames of {len(args.logs)} log(s), "
          f"{len(estimator.classes_)} actions ({', '.join(map(str, estimator.classes_))}), "
          f"{len(estimator.target_indices_)} forecast channels, {window}, "
          f"horizon {estimator.horizon}: "
          f"{estimator.n_parameters_:,} parameters, {len(history)} epochs in {fit_time:.0f} s.")
    best = estimator.best_epoch()
    monitor = estimator.monitor
    if best is not None and monitor in history[best - 1]:
        row = history[best - 1]
        part = ("the last recording, held out whole" if estimator.validation_ == "recordings"
                else f"the last {100 * estimator.validation_fraction:g} % of the frames")
        motion = estimator.motion_metric()
        loss = MOTION_ERROR_NAMES[motion[len("motion_"):]]
        scores = {"valid_mae": f"MAE {row.get('valid_mae', float('nan')):.3f} (training units)",
                  "valid_accuracy": f"accuracy {row.get('valid_accuracy', float('nan')):.3f}",
                  "valid_loss": f"total loss {row.get('valid_loss', float('nan')):.3f} (the "
                                f"loss it trains on, b1 x cross-entropy + b2 x {loss}; gmoe "
                                f"evaluate's has the MSE)"}
        watched = {"valid_loss": "total loss", f"valid_{motion}": f"motion loss ({loss})",
                   "valid_mae": "MAE"}.get(monitor, monitor)
        print(f"Kept epoch {best}, the best {watched} on the validation part ({part}): "
              + ", ".join(scores[key] for key in ("valid_mae", "valid_accuracy", "valid_loss")
                          if key in row) + ".")
    print(f"Saved to {args.out}")
    return 0


# ---------------------------------------------------------------------------------- evaluate
def _evaluate(args):
    import numpy as np
    import pandas as pd

    from .metrics import action_codes, evaluate
    from .preprocessing import split_pipeline
    from .references import persistence_scores
    from .reporting import format_table

    model = _load_model(args.model)
    X, y, groups = _load_logs(args.logs, labels=True)
    transformers, estimator = split_pipeline(model)
    try:
        metrics = evaluate(model, X, y, groups=groups)
    except ValueError as error:
        raise UsageError(str(error)) from None
    frames = np.asarray(X if transformers is None else transformers.transform(X), dtype=np.float64)
    # the references in the unit of the model's errors
    Z = estimator.units_.to_error_units(frames[:, estimator.target_indices_])
    codes = action_codes(estimator.classes_, y)
    references = persistence_scores(Z, codes, groups, window=estimator.input_window_,
                                    horizon=estimator.horizon,
                                    target_indices=np.arange(Z.shape[1]))
    rows = {type(estimator).__name__.replace("RegressorClassifier", ""): {
        **metrics, "parameters": estimator.n_parameters_}}
    for name, scores in references.items():
        rows[name] = {m: float(np.mean(v)) for m, v in scores.items()} | {"parameters": 0}
    table = pd.DataFrame.from_dict(rows, orient="index")
    print(f"{args.model} on {', '.join(args.logs)} ({len(X)} frames; scored on frames with a full "
          f"window and horizon), errors in SDs of the fit frames:")
    print(format_table(table))
    print("current action continues reads the current label, which the model never sees.")
    return 0


# ---------------------------------------------------------------------------------- predict
PREDICT_COLUMNS = """\
The table has one row per frame of the log and horizon step written:
  time           the log's own time of the frame the forecast is made at (its time
                 column: epoch seconds for the pipeline's logs); the window ends
                 there (the first window-1 frames use a window padded with the first
                 frame)
  elapsed_s      the same instant in seconds from the first frame of the log (the
                 index of sklearn_gmoe.datasets.load_recording)
  step           the forecast is for the frame `step` frames later (1: the next one)
  action         the most likely action at that step
  probability    its probability
  <channel>      the forecast of each channel, in the units of the log (rad, N, N m)
  <channel>_std  with --std: its standard deviation, in the same units
Steps written: by default step 1, every 5th step and the last (1,5,10,15,20,25 for
a horizon of 25: a quarter of the rows of every step); --steps 1,25 those; --steps
all every step of the horizon. A CSV (6 significant digits) unless the output ends
in .parquet (the forecasts and probabilities as float32, the times as float64)."""


def _predict_steps(text):
    """``--steps``: ``all``, or horizon steps (from 1, the next frame) separated by commas."""
    if text.strip().lower() == "all":
        return "all"
    steps = _whole_numbers(text)
    if steps is None:
        raise argparse.ArgumentTypeError(f"expected 'all' or horizon steps separated by commas "
                                         f"(1,5,25), got {text!r}")
    if min(steps) < 1:
        raise argparse.ArgumentTypeError(f"horizon steps count from 1 (the next frame) to the "
                                         f"model's horizon, got {min(steps)}")
    return steps


def _default_predict_steps(horizon):
    """The horizon steps ``gmoe predict`` writes by default: 1, every 5th and the last
    (``[1, 5, 10, 15, 20, 25]`` for 25, ``[1, 5, 10, 12]`` for 12, ``[1, 3]`` for 3)."""
    return sorted({1, *range(5, horizon + 1, 5), horizon})


class _Stages:
    """Progress over the stages of a command, on stderr: on a terminal with tqdm installed, a
    bar naming the stage (``[2/4] reading the log LOG (00:01)``), cleared at the end;
    otherwise one line as each stage starts; nothing with --quiet."""

    def __init__(self, args, total):
        self.total, self.done, self.bar, self.tqdm = total, 0, None, None
        self.quiet = args.quiet
        if self.quiet or not sys.stderr.isatty():
            return
        try:
            from tqdm.auto import tqdm
        except ImportError:
            return
        self.tqdm = tqdm

    def stage(self, text):
        if self.quiet:
            return
        self.done += 1
        if self.tqdm is None:
            print(f"gmoe: {text} ...", file=sys.stderr, flush=True)
            return
        shown = f"[{self.done}/{self.total}] {text}".replace("{", "{{").replace("}", "}}")
        if self.bar is None:
            self.bar = self.tqdm(file=sys.stderr, dynamic_ncols=True, leave=False,
                                 bar_format=shown + " ({elapsed})")
        else:
            self.bar.bar_format = shown + " ({elapsed})"
            self.bar.refresh()

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _size(path):
    size = os.path.getsize(path)
    return f"{size / 1e6:.1f} MB" if size >= 1e5 else f"{size / 1e3:.1f} kB"


def _predict(args):
    import importlib.util

    import numpy as np

    from .preprocessing import split_pipeline
    from .reporting import forecast_table
    from .windows import horizon_steps

    _check_out(args.out)
    parquet = args.out.lower().endswith(".parquet")
    no_parquet = UsageError(f"{args.out}: writing Parquet needs pyarrow (python -m pip install "
                            f"'sklearn-gmoe[parquet]'), or give a .csv file")
    if parquet and not any(importlib.util.find_spec(engine) for engine in ("pyarrow",
                                                                          "fastparquet")):
        raise no_parquet  # before any work
    stages = _Stages(args, total=4)
    try:
        stages.stage(f"loading the model {args.model}")
        model = _load_model(args.model)
        estimator = split_pipeline(model, fitted=False)[1]
        steps = (None if args.steps == "all" else _default_predict_steps(estimator.horizon)
                 if args.steps is None else list(args.steps))
        try:
            n_steps = len(horizon_steps(steps, estimator.horizon))  # before the work
        except ValueError as error:
            raise UsageError(str(error)) from None
        stages.stage(f"reading the log {args.log}")
        X, _, groups = _load_logs([args.log], labels=False)
        stages.stage(f"forecasting {len(X)} frames x {n_steps} steps")
        try:
            table = forecast_table(model, X, groups=groups, steps=steps, std=args.std,
                                   start_time=X.attrs.get("start_time"))
        except ValueError as error:
            raise UsageError(str(error)) from None
        stages.stage(f"writing {len(table)} rows to {args.out}")
        if parquet:
            # the forecasts in float32, the network's precision (half the size); times in full
            narrow = {c: np.float32 for c in table.columns[table.dtypes == np.float64]
                      if c not in ("time", "elapsed_s")}
            table = table.astype(narrow)
            try:
                _write_atomically(args.out, lambda path: table.to_parquet(path, index=False))
            except ImportError:
                raise no_parquet from None
        else:
            for column in ("time", "elapsed_s"):  # seconds to the microsecond, as in the logs
                if column in table:
                    table[column] = np.char.mod("%.6f", table[column].to_numpy(dtype=np.float64))
            _write_atomically(args.out, lambda path: table.to_csv(path, index=False,
                                                                  float_format="%.6g"))
    finally:
        stages.close()
    shown = "all" if steps is None else ",".join(map(str, steps))
    n_channels = len(estimator.target_names_)
    _say(args, f"Wrote {len(table)} rows ({len(X)} frames x {n_steps} steps: {shown}; "
               f"{n_channels} channels{', with their std' if args.std else ''}) to {args.out} "
               f"({_size(args.out)})")
    return 0


# ---------------------------------------------------------------------------------- replay
def _replay(args):
    from .replay import replay
    from .validation import DEFAULT_FRAME_RATE

    model = _load_model(args.model)
    X, y, _ = _load_logs([args.log], labels=False, split=False)
    rate = DEFAULT_FRAME_RATE if args.rate is None else args.rate
    try:
        replay(model, X, y, rate=rate, file=sys.stdout, adapt=args.adapt,
               adapt_forecast=args.adapt_forecast)
    except ValueError as error:
        raise UsageError(str(error)) from None
    return 0


# ---------------------------------------------------------------------------------- parser
def _parser():
    parser = argparse.ArgumentParser(
        prog="gmoe",
        description="Guided Mixture of Experts (Darvish, Ivaldi, Pucci, Humanoids 2022): "
                    "forecast actions, motion and shoe wrenches from wearable sensors.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--quiet", "-q", action="store_true",
                        help="no progress bars or progress messages")
    common.add_argument("--threads", type=_positive_int, default=THREADS, metavar="N",
                        help=f"torch threads (default {THREADS}: small networks gain little "
                             f"from more, and on a busy machine more threads wait on each "
                             f"other; give more on a machine of your own with idle cores)")

    demo = commands.add_parser(
        "demo", parents=[common], help="the paper's experiment (Table I, Figs. 4-5)",
        description="Train three networks, the package's default GMoE, the paper's GMoE "
                    "(PAPER_GMOE) and the paper's LSTM baseline, on the first 70 % of a "
                    "recording, stop early on the next 20 %, score them on the last 10 % next "
                    "to non-neural references, over --trials seeds; print the table and write "
                    "CSV/JSON and figures. Without LOG, on the embedded 480 s recording of the "
                    "paper's 4 actions.",
    )
    demo.add_argument("logs", nargs="*", metavar="LOG", help="your labelled logs instead")
    demo.add_argument("--mass", type=_positive_float, default=79.0, metavar="KG",
                      help="body mass of the subject of the logs, kg (default 79)")
    demo.add_argument("--trials", type=_positive_int, metavar="N",
                      help=f"fits of each network with its own seed (default {DEMO_TRIALS}, "
                           f"{QUICK['trials']} with --quick; the paper: {PAPER_TRIALS})")
    demo.add_argument("--max-epochs", type=_positive_int, metavar="N",
                      help=f"epoch cap, the same for every network (default {DEMO_MAX_EPOCHS}, "
                           f"to finish in about 10 minutes on 2 cores, {QUICK['max_epochs']} "
                           f"with --quick; the paper: {PAPER_MAX_EPOCHS} with early stopping)")
    demo.add_argument("--paper", action="store_true",
                      help=f"the paper's protocol: {PAPER_TRIALS} trials, up to "
                           f"{PAPER_MAX_EPOCHS} epochs (hours on a laptop)")
    demo.add_argument("--quick", action="store_true",
                      help=f"smoke test, not results: tiny networks, {QUICK['trials']} trials "
                           f"of {QUICK['max_epochs']} epochs and, without LOG, a "
                           f"{QUICK['duration']:g} s recording (seconds)")
    demo.add_argument("--out", default="gmoe-demo", metavar="DIR",
                      help="output folder, created if needed (default gmoe-demo)")
    demo.add_argument("--seed", type=int, default=0,
                      help="seed of the first trial, and of the embedded recording (default 0)")
    demo.set_defaults(run=_demo)

    train = commands.add_parser(
        "train", parents=[common], help="train GMoE on labelled logs",
        description="Train GMoERegressorClassifier(body_mass=MASS, random_state=SEED), the "
                    "package's default GMoE with every other parameter the estimator's default "
                    "(not the paper's network: that is PAPER_GMOE), forecasting the 66 joint "
                    "angles and 12 shoe wrenches, on one or more labelled logs. The options "
                    "below override those defaults; an option not given is not passed. Each "
                    "log, and each gap-free segment of a log, is a recording (groups): with two "
                    "or more, the last one is held out whole to stop training early, with one "
                    "the last 20 % of its frames (the estimator's validation='auto'). Saves the "
                    "model, which forecasts in the units of the logs (rad, N, N m), with "
                    "sklearn_gmoe.save as a safetensors model file (no code runs on load; "
                    "sklearn_gmoe.load reads it); an --out ending in .joblib writes a pickle "
                    "instead (load only pickles you trust). An existing --out is replaced only "
                    "once training has finished.",
    )
    train.add_argument("logs", nargs="+", metavar="LOG")
    train.add_argument("--mass", type=_positive_float, default=79.0, metavar="KG",
                       help="body mass of the subject, kg, the estimator's body_mass (default "
                            "79): the shoe wrenches are divided by the body weight inside the "
                            "model, which forecasts them in N and N m all the same")
    defaults = TRAIN_DEFAULTS
    train.add_argument("--gate", choices=("forest", "network"),
                       help=f"the action model: extra trees on summaries of the last 10 s, or "
                            f"the gate network, which the ONNX export takes (default: the "
                            f"estimator's, {defaults['gate']})")
    train.add_argument("--window", type=_positive_int, metavar="N",
                       help=f"past frames (default: the estimator's, {defaults['window']})")
    train.add_argument("--horizon", type=_positive_int, metavar="N",
                       help=f"future frames to forecast (default: the estimator's, "
                            f"{defaults['horizon']})")
    train.add_argument("--gate-hidden", type=_int_list, metavar="N,N",
                       help="units of the gate's dense layers (default: the estimator's, "
                            + ",".join(map(str, defaults["gate_hidden"])) + ")")
    train.add_argument("--expert-hidden", type=_positive_int, metavar="N",
                       help=f"LSTM units of each expert (default: the estimator's, "
                            f"{defaults['expert_hidden']})")
    train.add_argument("--max-epochs", type=_positive_int, metavar="N",
                       help=f"most epochs; early stopping on the validation MAE ends training "
                            f"sooner (default: the estimator's, {defaults['max_epochs']})")
    train.add_argument("--seed", type=int, default=0,
                       help="the estimator's random_state (default 0, where the estimator's "
                            "default is None: the same logs give the same model)")
    train.add_argument("--out", default="model.safetensors", metavar="FILE",
                       help="model file (default model.safetensors; .joblib: a pickle)")
    train.set_defaults(run=_train)

    evaluate = commands.add_parser(
        "evaluate", parents=[common], help="Table I metrics of a model on labelled logs",
        description="Total loss, accuracy and MAE (errors in SDs of the fit frames, on the "
                    "frames with a full window and horizon) of a model on labelled logs, next to the "
                    "zero-velocity and current-action references. The total loss is b1 x "
                    "cross-entropy + b2 x MSE whatever error the model trained on (the default "
                    "GMoE trains on the absolute error: its training loss, which 'gmoe train' "
                    "prints, is another number). MODEL is a file written by 'gmoe train': "
                    "safetensors (sklearn_gmoe.save), which runs no code when loaded; a file "
                    "ending in .joblib, .pkl or .pickle is a pickle, which runs the code it "
                    "holds: only load those you trust.",
    )
    evaluate.add_argument("model", metavar="MODEL")
    evaluate.add_argument("logs", nargs="+", metavar="LOG")
    evaluate.set_defaults(run=_evaluate)

    predict = commands.add_parser(
        "predict", parents=[common], help="forecast every frame of a log to a CSV or Parquet",
        description="Forecast the actions and channels of the next horizon frames after every "
                    "frame of a log, at a few horizon steps by default (--steps).",
        epilog=PREDICT_COLUMNS, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    predict.add_argument("model", metavar="MODEL")
    predict.add_argument("log", metavar="LOG")
    predict.add_argument("--out", default="predictions.csv",
                         help="CSV file (default predictions.csv); a name ending in .parquet "
                              "writes Parquet (needs pyarrow: the extra sklearn-gmoe[parquet])")
    predict.add_argument("--steps", type=_predict_steps, default=None, metavar="K,K|all",
                         help="the horizon steps to write, 1 = the next frame (default: 1, "
                              "every 5th and the last, 1,5,10,15,20,25 for a horizon of 25; "
                              "all: every step)")
    predict.add_argument("--std", action="store_true",
                         help="also the standard deviation of each forecast, <channel>_std")
    predict.set_defaults(run=_predict)

    replay = commands.add_parser(
        "replay", parents=[common], help="stream a log frame by frame through a model",
        description="Replay a log through a model one frame at a time (OnlinePredictor), at "
                    "the sensors' rate, printing the live next-action forecast (a line when "
                    "it changes and every 5 s of the log, beside the label measured at the "
                    "next frame when the log has one), then the latency of a step and, with "
                    "labels, how often the next action was right (sklearn_gmoe.replay.replay). "
                    "MODEL as for 'gmoe evaluate'.",
    )
    replay.add_argument("model", metavar="MODEL")
    replay.add_argument("log", metavar="LOG")
    replay.add_argument("--rate", type=float, default=None,
                        help="frames per second (default 25, the logs' rate; 0: as fast as "
                             "possible)")
    replay.add_argument("--adapt", action="store_true",
                        help="adapt the 90%% prediction intervals online to the misses so far "
                             "and report their coverage (a model with uncertainty)")
    replay.add_argument("--adapt-forecast", action="store_true",
                        help="adapt the forecasts online: scale each step's change from the "
                             "last frame by a gain fitted on the truths so far, and report "
                             "the gains")
    replay.set_defaults(run=_replay)
    return parser


_WARNED = set()


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings as one line each, each message once (every trial's evaluate warns alike)."""
    text = " ".join(str(message).split())
    if text not in _WARNED:
        _WARNED.add(text)
        print(f"gmoe: warning: {text}", file=sys.stderr)


def main(argv=None):
    """Run the ``gmoe`` command.

    Parameters
    ----------
    argv : list of str, default=None
        Arguments (without the program name); None reads ``sys.argv``.

    Returns
    -------
    status : int
        0 on success, 2 for bad input (a one-line message on stderr).

    Examples
    --------
    >>> from sklearn_gmoe.cli import main
    >>> main(["evaluate", "no-such-model.safetensors", "log.txt"])  # doctest: +SKIP
    gmoe: error: no-such-model.safetensors: no such file
    2
    """
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    previous = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        _threads(args)
        return args.run(args)
    except UsageError as error:
        print(f"gmoe: error: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gmoe: interrupted", file=sys.stderr)
        return 130
    finally:
        warnings.showwarning = previous

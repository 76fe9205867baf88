"""Progress bars: the epochs of a fit (EpochProgress) and the fits of an experiment."""

import pickle
import sys
from types import SimpleNamespace

import pytest

from sklearn_gmoe.progress import EpochProgress, FitsProgress


def fake_net(max_epochs, monitor="valid_mae"):
    """What the callback reads of a skorch net: max_epochs, monitor and the history, a row per
    epoch."""
    return SimpleNamespace(max_epochs=max_epochs, monitor=monitor, history=[])


def run_epochs(progress, net, rows):
    progress.on_train_begin(net)
    for row in rows:
        net.history.append(row)
        progress.on_epoch_end(net)


def last_frame(err):
    """The last state a tqdm bar drew (it redraws in place after a carriage return)."""
    return err.split("\r")[-1].strip()


def scored(values, key="valid_mae"):
    """History rows with ``key`` per epoch and skorch's ``<key>_best`` marks (a new lowest)."""
    rows = []
    for epoch, value in enumerate(values, start=1):
        best = value < min(values[: epoch - 1], default=float("inf"))
        rows.append({"epoch": epoch, "train_loss": 1.0 / epoch, "valid_loss": 1.5 / epoch,
                     key: value, f"{key}_best": best, "dur": 0.1})
    return rows


def test_epoch_bar_counts_the_epochs_and_shows_the_monitored_score(capsys):
    net = fake_net(max_epochs=4)
    progress = EpochProgress("GMoE", leave=True)
    rows = scored([0.5, 0.3, 0.4])
    run_epochs(progress, net, rows)
    bar = progress.bar_
    assert (bar.n, bar.total, bar.desc, bar.unit) == (3, 4, "GMoE", "epoch")
    # the last epoch's training loss and the score early stopping watches, 3 decimals, and the
    # best epoch on it so far (whose weights are kept), not the latest
    assert bar.postfix == "train_loss=0.333, valid_mae=0.400, best 2"
    assert "valid_loss" not in bar.postfix
    progress.on_train_end(net)  # four epochs allowed, three ran: it stopped early
    assert progress.bar_ is None and bar.disable  # closed, and not kept
    final = last_frame(capsys.readouterr().err)
    assert final.startswith("GMoE: 100%") and "3/3" in final
    assert final.endswith("train_loss=0.333, valid_mae=0.400, best 2, stopped early]")


def test_epoch_bar_shows_the_score_its_net_monitors():
    net = fake_net(max_epochs=3, monitor="valid_loss")
    progress = EpochProgress()
    rows = scored([0.5, 0.6, 0.7], key="valid_loss")
    run_epochs(progress, net, rows)
    assert progress.bar_.postfix == "train_loss=0.333, valid_loss=0.700, best 1"
    progress.on_train_end(net)
    # a history without skorch's marks: the lowest score so far
    net = fake_net(max_epochs=3, monitor="valid_motion_mse")
    rows = [{"train_loss": 1.0, "valid_motion_mse": v} for v in (0.9, 0.2, 0.4)]
    run_epochs(progress, net, rows)
    assert progress.bar_.postfix == "train_loss=1.000, valid_motion_mse=0.400, best 2"
    progress.on_train_end(net)


def test_epoch_bar_counts_the_epoch_early_stopping_ends_on(capsys):
    # skorch's early stopping stops in its on_epoch_end, before this callback's: the epoch it
    # stops on never reaches on_epoch_end, yet it ran, and its row is in the history
    net = fake_net(max_epochs=40)
    progress = EpochProgress("training", leave=True)
    rows = scored([0.5, 0.4, 0.3, 0.35, 0.36, 0.37, 0.38])
    run_epochs(progress, net, rows[:-1])
    assert progress.bar_.n == 6
    net.history.append(rows[-1])
    bar = progress.bar_
    progress.on_train_end(net)
    assert (bar.n, bar.total) == (7, 7)
    final = last_frame(capsys.readouterr().err)
    assert "7/7" in final and final.endswith("valid_mae=0.380, best 3, stopped early]")


def test_an_interrupted_fit_keeps_its_total_and_counts_complete_epochs(capsys):
    net = fake_net(max_epochs=10)
    net.interrupted_ = True  # Ctrl-C, as ForecastNet.fit_loop notes it
    progress = EpochProgress("x", leave=True)
    run_epochs(progress, net, scored([0.5, 0.4]))
    net.history.append({"epoch": 3})  # the epoch Ctrl-C cut short: no loss
    bar = progress.bar_
    progress.on_train_end(net)
    assert (bar.n, bar.total) == (2, 10)
    assert last_frame(capsys.readouterr().err).endswith("best 2, interrupted]")


def test_epoch_bar_counts_only_this_fits_epochs():
    # a warm start continues the history of the first fit
    net = fake_net(max_epochs=2)
    net.history.extend(scored([0.3, 0.2]))
    progress = EpochProgress()
    run_epochs(progress, net, scored([0.25]))
    assert progress.bar_.n == 1 and progress.bar_.total == 2
    progress.on_train_end(net)


def test_epoch_bar_shows_only_the_losses_it_has(capsys):
    net = fake_net(max_epochs=2)
    progress = EpochProgress(leave=True)
    run_epochs(progress, net, [{"train_loss": 0.25}, {"train_loss": 0.125}])
    assert progress.bar_.postfix == "train_loss=0.125"  # no validation: no score, no best
    progress.on_train_end(net)
    final = last_frame(capsys.readouterr().err)
    assert final.startswith("epochs: 100%") and "2/2" in final and "stopped" not in final


def test_epoch_bar_that_does_not_stay_is_cleared_at_the_end():
    net = fake_net(max_epochs=2)
    progress = EpochProgress("x")
    run_epochs(progress, net, [{"train_loss": 1.0}])
    bar = progress.bar_
    assert bar.leave is False
    progress.on_train_end(net)
    assert progress.bar_ is None and bar.disable


def test_without_tqdm_the_epoch_bar_does_nothing(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    net = fake_net(max_epochs=2)
    progress = EpochProgress("GMoE")
    run_epochs(progress, net, [{"train_loss": 1.0}, {"train_loss": 0.5}])
    assert progress.bar_ is None
    progress.on_train_end(net)
    assert capsys.readouterr().err == ""


def test_epoch_bar_in_a_fit_ends_with_the_fit_and_is_not_kept(capsys):
    from sklearn_gmoe import GMoERegressorClassifier
    from sklearn_gmoe.datasets import make_recording

    X, y = make_recording(duration=8.0, random_state=0)
    progress = EpochProgress("tiny", leave=True)
    est = GMoERegressorClassifier(horizon=2, targets=["l_shoe_fz"], gate_hidden=(4,),
                                  expert_hidden=2, max_epochs=2, random_state=0,
                                  linear_path=None, uncertainty=False,  # fast
                                  callbacks=[("progress", progress)]).fit(X, y)
    final = last_frame(capsys.readouterr().err)
    assert final.startswith("tiny: 100%") and "2/2" in final
    assert f"train_loss={est.history_[-1, 'train_loss']:.3f}" in final
    assert f"{est.monitor}={est.history_[-1, est.monitor]:.3f}" in final
    assert f"best {est.best_epoch()}" in final
    assert progress.bar_ is None
    pickle.dumps(est)  # no bar (and its stream) inside the fitted model


def test_epoch_bar_of_a_fit_that_stops_early_ends_on_the_epochs_run(capsys):
    from sklearn_gmoe import GMoERegressorClassifier
    from sklearn_gmoe.datasets import make_recording

    X, y = make_recording(duration=8.0, random_state=0)
    progress = EpochProgress("tiny", leave=True)
    # no improvement can reach tol: early stopping ends the fit after its second epoch
    est = GMoERegressorClassifier(horizon=2, targets=["l_shoe_fz"], gate_hidden=(4,),
                                  expert_hidden=2, max_epochs=5, patience=1, tol=1e3,
                                  random_state=0, linear_path=None, uncertainty=False,
                                  callbacks=[("progress", progress)]).fit(X, y)
    ran = len(est.history_)
    assert ran < est.max_epochs
    final = last_frame(capsys.readouterr().err)
    assert final.startswith("tiny: 100%") and f"{ran}/{ran}" in final
    assert f"{est.monitor}={est.history_[-1, est.monitor]:.3f}" in final
    assert final.endswith(f"best {est.best_epoch()}, stopped early]")


def test_the_best_epoch_is_the_last_marked_best_else_the_lowest():
    from sklearn_gmoe.progress import best_epoch

    rows = scored([0.5, 0.3, 0.4, 0.3])  # a tie is no new best: skorch marks the first
    assert best_epoch(rows, "valid_mae") == 2
    assert best_epoch(rows, "valid_loss") == 4  # no marks: the lowest
    assert best_epoch([{"valid_mae": 0.5}, {"valid_mae": 0.2}], "valid_mae") == 2  # no "epoch"
    assert best_epoch([{"epoch": 1, "train_loss": 0.9}], "valid_mae") is None  # never validated
    assert best_epoch([dict(row, valid_mae_best=False) for row in rows], "valid_mae") is None


def test_a_fitted_estimators_best_epoch_is_the_bars(fitted):
    from sklearn_gmoe.progress import best_epoch

    scores = fitted.history_[:, fitted.monitor]
    assert fitted.best_epoch() == best_epoch(fitted.history_, fitted.monitor)
    assert fitted.best_epoch() == 1 + scores.index(min(scores))


def test_the_fits_bar_counts_fits_and_says_what_runs(capsys):
    bars = FitsProgress(True, total=6)
    assert (bars.bar.total, bars.bar.desc, bars.bar.unit) == (6, "fits", "fit")
    bars.status("references")
    assert last_frame(capsys.readouterr().err).startswith("references:   0%")
    bars.update()
    bars.update()
    assert bars.bar.n == 2 and bars.bar.desc.rstrip(": ") == "fits"  # back after the status
    bars.write("trial 1/3 (seed 0): done")
    bars.close()
    err = capsys.readouterr().err
    assert "trial 1/3 (seed 0): done\n" in err
    assert last_frame(err).startswith("fits:  33%") and "2/6" in last_frame(err)


def test_a_disabled_fits_bar_prints_nothing(capsys):
    bars = FitsProgress(False, total=3)
    assert bars.bar is None
    bars.status("references")
    bars.update()
    bars.write("a line")
    bars.close()
    assert capsys.readouterr().err == ""


def test_without_tqdm_the_fits_bar_prints_the_lines_only(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    bars = FitsProgress(True, total=3)
    assert bars.bar is None
    bars.status("references")
    bars.update()
    bars.write("trial 1/1 (seed 0): GMoE loss 1.000")
    bars.close()
    captured = capsys.readouterr()
    assert captured.err == "trial 1/1 (seed 0): GMoE loss 1.000\n" and captured.out == ""


@pytest.mark.parametrize("leave", [False, True])
def test_the_callback_keeps_its_parameters(leave):
    # a scikit-learn-style parameter set: skorch clones callbacks through get_params
    progress = EpochProgress("label", leave=leave)
    assert progress.get_params() == {"desc": "label", "leave": leave}

"""Progress bars: the epochs of a fit (EpochProgress) and the fits of an experiment."""

import pickle
import sys
from types import SimpleNamespace

import pytest

from sklearn_gmoe.progress import EpochProgress, FitsProgress


def fake_net(max_epochs):
    """What the callback reads of a skorch net: max_epochs and the history, row per epoch."""
    return SimpleNamespace(max_epochs=max_epochs, history=[])


def run_epochs(progress, net, rows):
    progress.on_train_begin(net)
    for row in rows:
        net.history.append(row)
        progress.on_epoch_end(net)


def last_frame(err):
    """The last state a tqdm bar drew (it redraws in place after a carriage return)."""
    return err.split("\r")[-1].strip()


def test_epoch_bar_counts_the_epochs_and_shows_the_losses(capsys):
    net = fake_net(max_epochs=4)
    progress = EpochProgress("GMoE", leave=True)
    rows = [{"train_loss": 1.0 / e, "valid_loss": 1.5 / e, "dur": 0.1} for e in (1, 2, 3)]
    run_epochs(progress, net, rows)
    bar = progress.bar_
    assert (bar.n, bar.total, bar.desc, bar.unit) == (3, 4, "GMoE", "epoch")
    assert bar.postfix == "train_loss=0.333, valid_loss=0.500"  # the last epoch's, 3 decimals
    progress.on_train_end(net)
    assert progress.bar_ is None and bar.disable  # closed, and not kept
    final = last_frame(capsys.readouterr().err)
    assert final.startswith("GMoE:  75%")
    assert "3/4" in final and final.endswith("train_loss=0.333, valid_loss=0.500]")


def test_epoch_bar_shows_only_the_losses_it_has(capsys):
    net = fake_net(max_epochs=2)
    progress = EpochProgress(leave=True)
    run_epochs(progress, net, [{"train_loss": 0.25}, {"train_loss": 0.125}])
    assert progress.bar_.postfix == "train_loss=0.125"
    progress.on_train_end(net)
    final = last_frame(capsys.readouterr().err)
    assert final.startswith("epochs: 100%") and "2/2" in final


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
    assert f"valid_loss={est.history_[-1, 'valid_loss']:.3f}" in final
    assert progress.bar_ is None
    pickle.dumps(est)  # no bar (and its stream) inside the fitted model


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

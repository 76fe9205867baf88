"""Progress bars (tqdm, on stderr; nothing without tqdm): over the epochs of a fit, as a skorch
callback, and over the fits of an experiment."""

import sys

from skorch.callbacks import Callback

__all__ = ["EpochProgress", "FitsProgress", "best_epoch"]


class EpochProgress(Callback):
    """A skorch callback drawing a tqdm progress bar over the epochs of a fit (on stderr).

    The bar shows the last epoch's training loss and the score early stopping watches (the
    net's ``monitor``, ``valid_mae`` for the default GMoE), and the best epoch so far on it,
    the one whose weights the network keeps (``best 3``). When training stops early its count
    and total are the epochs that ran (``7/7``, ``stopped early``); interrupted (Ctrl-C), the
    total stays ``max_epochs``.

    Does nothing when tqdm is not installed.

    Parameters
    ----------
    desc : str, default="epochs"
        Label of the bar.
    leave : bool, default=False
        Keep the bar on screen when training ends.

    Examples
    --------
    >>> from sklearn_gmoe import GMoERegressorClassifier
    >>> from sklearn_gmoe.progress import EpochProgress
    >>> est = GMoERegressorClassifier(callbacks=[("progress", EpochProgress("GMoE"))])
    """

    def __init__(self, desc="epochs", leave=False):
        self.desc = desc
        self.leave = leave

    def on_train_begin(self, net, **kwargs):
        try:
            from tqdm.auto import tqdm
        except ImportError:
            self.bar_ = None
            return
        self.start_ = len(net.history)  # a warm start continues the history
        self.bar_ = tqdm(total=net.max_epochs, desc=self.desc, unit="epoch", leave=self.leave,
                         file=sys.stderr, dynamic_ncols=True)

    def _epochs(self, net):
        """The epochs of this fit that ran to their end (an interrupted one has no loss)."""
        return [row for row in list(net.history)[self.start_:] if "train_loss" in row]

    def _show(self, net, epochs, note=None):
        bar = self.bar_
        monitor = getattr(net, "monitor", "valid_loss") or "valid_loss"
        shown = []
        if epochs:
            row = epochs[-1]
            shown = [f"{key}={row[key]:.3f}" for key in dict.fromkeys(("train_loss", monitor))
                     if key in row]
            best = best_epoch(net.history, monitor)
            if best is not None:
                shown.append(f"best {best}")
        if note:
            shown.append(note)
        bar.set_postfix_str(", ".join(shown), refresh=False)
        bar.update(len(epochs) - bar.n)

    def on_epoch_end(self, net, **kwargs):
        if getattr(self, "bar_", None) is not None:
            self._show(net, self._epochs(net))

    def on_train_end(self, net, **kwargs):
        bar = getattr(self, "bar_", None)
        if bar is not None:
            # Early stopping stops in its own on_epoch_end, which runs before this callback's:
            # the last epoch is counted here.
            epochs = self._epochs(net)
            note = None
            if len(epochs) < bar.total:
                if getattr(net, "interrupted_", False):
                    note = "interrupted"
                else:
                    bar.total = len(epochs)
                    note = "stopped early"
            self._show(net, epochs, note)
            bar.close()
        self.bar_ = None  # a fitted model pickles without the bar


def best_epoch(history, monitor):
    """The epoch (from 1) of a skorch ``history`` best on ``monitor`` so far: that of the
    weights early stopping keeps (``load_best=True``), and of a fitted estimator's
    ``best_epoch()``.

    It is the last epoch marked ``<monitor>_best`` (skorch's scoring marks each new best), or,
    where no epoch has such a mark, the one of the lowest ``monitor``.

    Parameters
    ----------
    history : skorch.history.History or list of dict
        One row (dict) per epoch, as ``net.history``.
    monitor : str
        The score, lower is better (e.g. ``"valid_mae"``).

    Returns
    -------
    epoch : int or None
        The row's ``epoch`` (its position from 1 in a history without them); None where no row
        has ``monitor`` (no epoch was validated) or none is marked best.

    Examples
    --------
    >>> from sklearn_gmoe.progress import best_epoch
    >>> history = [{"epoch": 1, "valid_mae": 0.5, "valid_mae_best": True},
    ...            {"epoch": 2, "valid_mae": 0.4, "valid_mae_best": True},
    ...            {"epoch": 3, "valid_mae": 0.45, "valid_mae_best": False}]
    >>> best_epoch(history, "valid_mae")
    2
    >>> best_epoch([{"valid_mae": 0.5}, {"valid_mae": 0.3}], "valid_mae")
    2
    >>> best_epoch([{"epoch": 1, "train_loss": 0.9}], "valid_mae") is None
    True
    """
    rows = [row for row in history if monitor in row]
    if not rows:
        return None
    key = f"{monitor}_best"
    if any(key in row for row in rows):
        marked = [row for row in rows if row.get(key)]
        row = marked[-1] if marked else None
    else:
        row = min(rows, key=lambda r: r[monitor])
    if row is None:
        return None
    return row.get("epoch", list(history).index(row) + 1)


class FitsProgress:
    """A tqdm bar over the fits, and one-line messages that do not break it (stderr)."""

    def __init__(self, enabled, total):
        self.bar = None
        self.enabled = enabled
        if enabled:
            try:
                from tqdm.auto import tqdm
            except ImportError:
                return
            self.bar = tqdm(total=total, desc="fits", unit="fit", file=sys.stderr,
                            dynamic_ncols=True)

    def status(self, text):
        if self.bar is not None:
            self.bar.set_description(text)

    def update(self):
        if self.bar is not None:
            self.bar.set_description("fits")
            self.bar.update()

    def write(self, text):
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr)

    def close(self):
        if self.bar is not None:
            self.bar.close()

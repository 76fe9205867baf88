"""Progress bars (tqdm, on stderr; nothing without tqdm): over the epochs of a fit, as a skorch
callback, and over the fits of an experiment."""

import sys

from skorch.callbacks import Callback

__all__ = ["EpochProgress", "FitsProgress"]


class EpochProgress(Callback):
    """A skorch callback drawing a tqdm progress bar over the epochs of a fit (on stderr).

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
        self.bar_ = tqdm(total=net.max_epochs, desc=self.desc, unit="epoch", leave=self.leave,
                         file=sys.stderr, dynamic_ncols=True)

    def on_epoch_end(self, net, **kwargs):
        bar = getattr(self, "bar_", None)
        if bar is not None:
            row = net.history[-1]
            shown = {key: f"{row[key]:.3f}" for key in ("train_loss", "valid_loss") if key in row}
            bar.set_postfix(shown, refresh=False)
            bar.update()

    def on_train_end(self, net, **kwargs):
        bar = getattr(self, "bar_", None)
        if bar is not None:
            bar.close()
        self.bar_ = None  # a fitted model pickles without the bar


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

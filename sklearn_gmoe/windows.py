"""Windows of frames as the networks see them: training datasets, mini-batches and forward
passes over the windows of a recording, chunk by chunk."""

import numpy as np
import torch

from .network import Forecast

__all__ = ["PREDICT_CHUNK", "WindowDataset", "NoSingletonBatches", "forward_chunks",
           "horizon_steps"]

#: Windows per forward pass at prediction time: bounds memory on long recordings.
PREDICT_CHUNK = 2048


class WindowDataset(torch.utils.data.Dataset):
    """Input windows with their future actions and motion, as tensors.

    Parameters
    ----------
    windows : array-like of shape (n, window, n_channels)
        Standardized input windows.
    actions : array-like of int, shape (n, horizon)
        Action code at each horizon step.
    motion : array-like of shape (n, horizon, n_targets)
        Standardized targets at each horizon step.
    recordings : array-like of shape (n,), default=None
        The recording of each window, for choices made recording by recording.
    gate : array-like of shape (n, n_columns), default=None
        What a classifier gate gives the network with each window (its action
        log-probabilities): kept beside the windows, they join each window's frames as
        columns after its channels only in :meth:`inputs` (the network's input, a batch at a
        time), so that they take no memory per frame of the windows.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_gmoe.windows import WindowDataset
    >>> data = WindowDataset(np.zeros((4, 3, 2)), np.ones((4, 5), int), np.zeros((4, 5, 1)))
    >>> window, (actions, motion) = data[0]
    >>> len(data), tuple(window.shape), actions.dtype, tuple(motion.shape)
    (4, (3, 2), torch.int64, (5, 1))
    """

    def __init__(self, windows, actions, motion, recordings=None, gate=None):
        self.windows = torch.as_tensor(windows, dtype=torch.float32)
        self.actions = torch.as_tensor(actions, dtype=torch.int64)
        self.motion = torch.as_tensor(motion, dtype=torch.float32)
        self.recordings = None if recordings is None else np.asarray(recordings)
        self.gate = None if gate is None else torch.as_tensor(gate, dtype=torch.float32)

    def __len__(self):
        return len(self.windows)

    def __getitem__(self, i):
        return self.inputs(i), (self.actions[i], self.motion[i])

    def inputs(self, rows):
        """The network's input for the windows ``rows`` (an index, slice or index array): the
        windows, with ``gate``'s columns after the channels of each frame."""
        windows = self.windows[rows]
        if self.gate is None:
            return windows
        gate = self.gate[rows].unsqueeze(-2).expand(*windows.shape[:-1], -1)
        return torch.cat([windows, gate], dim=-1)

    def subset(self, rows):
        """A dataset of the windows ``rows`` (an index array), with their targets."""
        recordings = None if self.recordings is None else self.recordings[np.asarray(rows)]
        return WindowDataset(self.windows[rows], self.actions[rows], self.motion[rows], recordings,
                             None if self.gate is None else self.gate[rows])


class NoSingletonBatches(torch.utils.data.Sampler):
    """Mini-batches of ``batch_size`` indices of ``sampler``, none of a single index.

    Batch normalization cannot train on one sample. Where the last batch would hold one index,
    the batch before it gives it one of its own (sizes ``batch_size - 1`` and 2); a dataset of
    one sample gives the batch ``[i, i]``, whose mean loss is that sample's. Every other batch
    is what ``DataLoader(batch_size=batch_size)`` gives, in the same order.

    Examples
    --------
    >>> from sklearn_gmoe.windows import NoSingletonBatches
    >>> list(NoSingletonBatches(range(7), batch_size=3))
    [[0, 1, 2], [3, 4], [5, 6]]
    """

    def __init__(self, sampler, batch_size):
        self.sampler = sampler
        self.batch_size = batch_size

    def __iter__(self):
        batches = list(torch.utils.data.BatchSampler(self.sampler, self.batch_size, drop_last=False))
        if batches and len(batches[-1]) == 1:
            if len(batches) > 1:
                batches[-1].insert(0, batches[-2].pop())
            else:
                batches[-1].append(batches[-1][0])
        return iter(batches)

    def __len__(self):
        return -(-len(self.sampler) // self.batch_size)


def forward_chunks(module, Xs, rows, motion=True, device="cpu"):
    """The network on the windows ``Xs[rows]``, :data:`PREDICT_CHUNK` windows at a time, in
    inference mode (memory bounded by a chunk besides what the caller keeps).

    Yields ``(rows slice, forecast)``, ``forecast`` the network's
    :class:`~sklearn_gmoe.network.Forecast` with numpy arrays for tensors (its variance from a
    network with a spread). Without ``motion`` only the action part runs (the gate): the
    forecast's ``motion`` is None.
    """
    module.eval()
    for start in range(0, len(rows), PREDICT_CHUNK):
        with torch.inference_mode():
            batch = torch.from_numpy(Xs[rows[start : start + PREDICT_CHUNK]]).to(device)
            out = module(batch) if motion else Forecast(module.action_log_proba(batch), None)
            out = Forecast(*(None if part is None else part.cpu().numpy() for part in out))
        yield slice(start, start + len(batch)), out


def horizon_steps(steps, horizon):
    """0-based positions of the 1-based horizon ``steps`` (all ``horizon`` when None), or a
    clear error.

    Examples
    --------
    >>> from sklearn_gmoe.windows import horizon_steps
    >>> horizon_steps([1, 25], horizon=25)
    array([ 0, 24])
    """
    if steps is None:
        return np.arange(horizon)
    values = np.asarray(steps)
    if values.ndim != 1 or values.size == 0 or values.dtype.kind not in "iu" \
            or values.min() < 1 or values.max() > horizon:
        raise ValueError(f"steps must be horizon steps from 1 to {horizon} (1 is the next "
                         f"frame); got {steps!r}.")
    return values - 1

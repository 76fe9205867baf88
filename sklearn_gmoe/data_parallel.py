"""Data-parallel training: one GMoE trained by several processes at once, each on its share of
every mini-batch, through skorch's :class:`~skorch.hf.AccelerateMixin` and Hugging Face
Accelerate (PyTorch's DistributedDataParallel: gloo between CPU processes, NCCL between GPUs).

:class:`AcceleratedGMoERegressorClassifier` is :class:`~sklearn_gmoe.GMoERegressorClassifier`
launched as several processes (``accelerate launch --num_processes N train.py``; user guide,
"Training on many recordings"). Every process is given all the frames; the network's training
steps split each mini-batch of ``batch_size`` windows among the processes and average their
gradients; everything else (the windows, the closed-form paths, the validation, early stopping,
the spreads and their calibration) runs whole and identically on every process, which all end
with the same fitted model. Accelerate is an optional dependency: ``pip install
"sklearn-gmoe[accelerate]"``.
"""

import hashlib
import os

import numpy as np
import torch
from skorch.hf import AccelerateMixin
from sklearn.utils.validation import check_is_fitted

from .estimator import GMoERegressorClassifier

__all__ = ["AcceleratedGMoERegressorClassifier"]

#: The parameters of the data-parallel estimator that an ordinary one does not have.
_LAUNCH_PARAMS = ("accelerator", "unwrap_after_train", "callbacks__print_log__sink")
#: skorch's own state of a fitted net, which ``initialize()`` rebuilds.
_SKORCH_STATE = ("prefixes_", "cuda_dependent_attributes_", "init_context_", "initialized_",
                 "virtual_params_", "history_")


def _accelerate():
    """The ``accelerate`` package, or an error that says how to install it."""
    try:
        import accelerate
    except ImportError:
        raise ImportError(
            'AcceleratedGMoERegressorClassifier trains with Hugging Face Accelerate, which is not '
            'installed: pip install "sklearn-gmoe[accelerate]" (with -c constraints.txt in a '
            'checkout of sklearn-gmoe).') from None
    return accelerate


def _silent(text):
    """Print nothing: the sink of the callbacks of the processes other than the main one."""


def _fingerprint(*arrays):
    """A digest of the lengths, the column names and about a thousand evenly spaced rows of
    each array (or DataFrame, or None): the same on processes given the same frames. None for
    what is not frames (fit's own checks then say why)."""
    digest = hashlib.sha256()
    try:
        for array in arrays:
            if array is None:
                digest.update(b"none;")
                continue
            step = max(1, len(array) // 1000)
            values = np.asarray(getattr(array, "iloc", array)[::step])
            columns = list(getattr(array, "columns", ()))
            digest.update(f"{len(array)};{columns!r};".encode())
            digest.update(values.tobytes() if values.dtype.kind in "biuf"
                          else repr(values.tolist()).encode())
    except Exception:  # not frames: nothing to compare
        return None
    return digest.hexdigest()


class AcceleratedGMoERegressorClassifier(AccelerateMixin, GMoERegressorClassifier):
    """The Guided Mixture of Experts trained by several processes at once (data parallel).

    :class:`~sklearn_gmoe.GMoERegressorClassifier`, whose training steps run on every process
    of a launch (``accelerate launch --num_processes N train.py``; user guide, "Training on
    many recordings") through skorch's :class:`~skorch.hf.AccelerateMixin` and Hugging Face
    Accelerate: PyTorch's DistributedDataParallel, gloo between CPU processes, NCCL between
    GPUs. Each step's mini-batch of ``batch_size`` windows is split among the N processes and
    their gradients averaged: ``batch_size`` is the global batch, the windows of a step of
    all the processes together (a multiple of N, at least 2 N), so that an epoch is as many
    steps of as many windows as on one process, each process computing ``1 / N`` of each.
    ``epoch_windows`` bounds the windows of an epoch, all processes together.

    Every process is given all the frames (the same ``X``, ``y`` and ``groups``: checked).
    What does not train by mini-batches runs whole, and identically, on every process: the
    windows, the closed-form linear paths, the validation and early stopping, the spreads and
    their calibration. Every process ends with the same fitted model, on the CPU: it
    predicts as any estimator, and its :meth:`to_estimator` is one, to save, load, export and
    run online. Launched as one process (``python train.py``), it trains exactly as
    :class:`~sklearn_gmoe.GMoERegressorClassifier` does.

    Parameters
    ----------
    accelerator : accelerate.Accelerator or None, default=None
        The launch's processes and devices, and Accelerate's options (mixed precision and
        gradient accumulation: the tests check their defaults, full precision and none). None:
        ``Accelerator(cpu=not torch.cuda.is_available())``, made by the first :meth:`fit`, in
        the process that runs it (with ``ACCELERATE_USE_CPU=1`` in the launch's environment,
        the CPU even where there are GPUs).
    unwrap_after_train : bool, default=True
        skorch's: undo Accelerate's mixed precision wrapping of the network after training.
    **kwargs
        The parameters of :class:`~sklearn_gmoe.GMoERegressorClassifier`, by name, but
        ``device``, which stays None: the network trains on the accelerator's device (each
        process's GPU, or the CPU) and the fitted one is on the CPU.

    Attributes
    ----------
    accelerator : accelerate.Accelerator
        After :meth:`fit`, the accelerator it trained with.

    See Also
    --------
    sklearn_gmoe.GMoERegressorClassifier : The same model, trained by one process.

    Notes
    -----
    The fitted attributes are those of :class:`~sklearn_gmoe.GMoERegressorClassifier`. In
    ``history_``, the training scores (``train_loss``, ...) are those of each process's share
    of the batches; the validation scores (``valid_loss``, ...) are those of all the
    validation windows, the same on every process. Where the last batch of an epoch has fewer
    than ``batch_size`` windows, Accelerate fills it up with windows of the epoch's first
    batch, which then train twice that epoch.

    Examples
    --------
    One process (no launch) trains as ``GMoERegressorClassifier`` does:

    >>> from sklearn_gmoe.data_parallel import AcceleratedGMoERegressorClassifier
    >>> from sklearn_gmoe.datasets import make_recording
    >>> X, y = make_recording(duration=30.0, random_state=0)
    >>> est = AcceleratedGMoERegressorClassifier(
    ...     horizon=4, targets=["l_shoe_fz", "r_shoe_fz"], gate_hidden=(8,), expert_hidden=4,
    ...     max_epochs=2, random_state=0).fit(X, y)
    >>> est.accelerator.num_processes, est.predict(X).shape
    (1, (750, 4, 2))
    >>> type(est.to_estimator()).__name__
    'GMoERegressorClassifier'

    Every process of a launch (``accelerate launch --num_processes 2 train.py``) fits on all
    the frames and holds the fitted model; one of them saves it:

    >>> import os, tempfile
    >>> from sklearn_gmoe import load, save
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = os.path.join(tmp, "model.safetensors")
    ...     if est.accelerator.is_main_process:
    ...         save(est.to_estimator(), path)
    ...     again = load(path)
    >>> bool((again.predict(X) == est.predict(X)).all())
    True
    """

    def __init__(self, *, accelerator=None, **kwargs):
        super().__init__(accelerator=accelerator, **kwargs)

    # ------------------------------------------------------------------ the launch
    def _launch(self):
        """The accelerator: ``accelerator``, or one made now for this process (see the
        parameter)."""
        accelerate = _accelerate()
        if self.accelerator is None:
            self.accelerator = accelerate.Accelerator(cpu=not torch.cuda.is_available())
        return self.accelerator

    def initialize(self):
        """skorch's initialization with the accelerator (made first if ``accelerator=None``)."""
        self._launch()
        return super().initialize()

    def fit(self, X, y, groups=None):
        """Train the network on the frames, every process of the launch on its share of each
        mini-batch.

        Every process calls ``fit`` with all the frames: the same ``X``, ``y`` and ``groups``
        (checked). See :meth:`GMoERegressorClassifier.fit <sklearn_gmoe.GMoERegressorClassifier.fit>`
        for the rest.

        Parameters
        ----------
        X : array-like or DataFrame of shape (n_frames, n_channels)
            Frames in time order.
        y : array-like of shape (n_frames,)
            Action label of each frame.
        groups : array-like of shape (n_frames,), default=None
            Recording of each frame.

        Returns
        -------
        self
            The fitted estimator, the same on every process, on the CPU.

        Raises
        ------
        ValueError
            When the processes were given different frames, when the accelerator does not see
            the launch's processes, or when ``batch_size`` does not split among them.
        """
        accelerator = self._launch()
        processes = accelerator.num_processes
        launched = int(os.environ.get("WORLD_SIZE", "1"))
        if launched > processes:
            raise ValueError(
                f"This process is one of {launched} launched (WORLD_SIZE={launched}), but its "
                f"accelerator trains alone ({accelerator.distributed_type}): each process would "
                f"train a model of its own. On a machine without GPUs, pass "
                f"Accelerator(cpu=True) or launch with ACCELERATE_USE_CPU=1 (accelerator=None "
                f"chooses the CPU there itself).")
        batch_size = self.get_params_for("iterator_train").get("batch_size", self.batch_size)
        if processes > 1 and batch_size != -1 and (batch_size % processes or batch_size < 2 * processes):
            raise ValueError(
                f"batch_size={batch_size} windows a step are split among the {processes} "
                f"processes: it must be a multiple of {processes}, and at least {2 * processes} "
                f"(batch normalization needs two windows on each process).")
        if self.device is not None:
            raise ValueError(
                f"device={self.device!r}: the network trains on the accelerator's device (each "
                f"process's GPU, or the CPU); leave device=None.")
        if processes > 1:
            from accelerate.utils import gather_object

            prints = gather_object([_fingerprint(X, y, groups)])
            if len(set(prints)) > 1:
                raise ValueError(
                    f"The {processes} processes were given different frames: each must call fit "
                    f"with all of them (the same X, y and groups); the training windows of each "
                    f"step are split among the processes, not the recordings.")
        # The estimator's fit, on the accelerator's device (its seeds too); the fitted network
        # is then put on the CPU, device=None again.
        self.device = str(accelerator.device)
        try:
            super().fit(X, y, groups)
        finally:
            self._end_training()  # already done, unless training failed
            self.device = None
            if hasattr(self, "module_"):
                self.module_.to("cpu")
        return self

    # ------------------------------------------------------------------ skorch hooks
    def _initialize_accelerator(self):
        """skorch's preparation of the optimizer by the accelerator. The network (``module_``)
        stays as it is: its data-parallel copy is made when training begins, after the closed
        forms have fixed their layers (:meth:`on_train_begin`), and runs the training steps
        only."""
        if not self._wrapped_with_accelerator:
            for name in self._optimizers:
                setattr(self, f"{name}_", self.accelerator.prepare(getattr(self, f"{name}_")))
            self._wrapped_with_accelerator = True
        return self

    def _validate_params(self):
        # skorch's checks: the mixin's refusal of a device is for the user's (fit refuses it);
        # the device fit sets is the accelerator's.
        super(AccelerateMixin, self)._validate_params()

    def _initialize_callbacks(self):
        """skorch's callbacks; those that print (with ``verbose``) print on the main process
        only."""
        sink = print if self.accelerator.is_main_process else _silent
        if self.callbacks__print_log__sink == "auto":  # skorch's choice prints even at verbose=0
            self.callbacks__print_log__sink = sink
        super()._initialize_callbacks()
        for _, callback in self.callbacks_:
            if getattr(callback, "sink", None) is print:
                callback.sink = sink
        return self

    def on_train_begin(self, net, X=None, y=None, **kwargs):
        """Put the network on the accelerator's device and make its data-parallel copy for
        the training steps (PyTorch's DistributedDataParallel, by the accelerator), which
        starts every process from process 0's weights. The spread heads, trained after the
        network (their weights stay at zero until then), are left out of it."""
        super().on_train_begin(net, X=X, y=y, **kwargs)
        self.module_.to(self.device)  # the CPU's after an earlier fit (warm_start)
        spread = getattr(self.module_.experts, "spread", None)
        heads = [] if spread is None else [param for param in spread.parameters() if param.requires_grad]
        for param in heads:
            param.requires_grad_(False)
        # What lasts while training runs (in a dict: skorch registers a network set as an
        # attribute as one of its own components).
        self._training_ = {"replicas": self.accelerator.prepare_model(self.module_),
                           "spread_heads": heads}

    def train_step(self, batch, **fit_params):
        """skorch's accelerated training step, through the network's data-parallel copy: the
        gradients are averaged over the processes' shares of the batch."""
        network, self.module_ = self.module_, self._training_["replicas"]
        try:
            return super().train_step(batch, **fit_params)
        finally:
            self.module_ = network

    def run_single_epoch(self, iterator, training, prefix, step_fn, **fit_params):
        """skorch's epoch; after its training steps every process takes process 0's buffers
        (batch normalization's statistics), as DistributedDataParallel gives them before each
        step: the validation, and so early stopping, is then the same on every process."""
        super().run_single_epoch(iterator, training, prefix, step_fn, **fit_params)
        if training:
            from accelerate.utils import broadcast

            broadcast(list(self.module_.buffers()), from_process=0)

    def get_iterator(self, dataset, training=False):
        """The mini-batches, by Accelerate's data loader, on the accelerator's device. Training:
        each process takes its share of every batch of ``batch_size`` windows (drawn as on one
        process, the same draw on every process); where a last batch has fewer, it is filled
        up with the epoch's first windows. Validation: every window, on every process."""
        from accelerate.data_loader import prepare_data_loader

        iterator = super(AccelerateMixin, self).get_iterator(dataset, training=training)
        accelerator = self.accelerator
        processes = accelerator.num_processes if training else 1
        if processes > 1:
            # Whole batches, each split: a last batch of one window is filled up, not merged.
            batches = iterator.batch_sampler
            kwargs = self.get_params_for("iterator_train")
            kwargs.pop("batch_size", None)
            kwargs.pop("shuffle", None)
            iterator = self.iterator_train(dataset, batch_sampler=torch.utils.data.BatchSampler(
                batches.sampler, batches.batch_size, drop_last=False), **kwargs)
        return prepare_data_loader(
            iterator, device=accelerator.device, num_processes=processes,
            process_index=accelerator.process_index if training else 0, split_batches=True,
            put_on_device=True, rng_types=list(accelerator.rng_types) if training else None,
            even_batches=True)

    def evaluation_step(self, batch, training=False):
        """skorch's evaluation of a batch, on this process alone (the validation windows are
        whole on every process: nothing to gather)."""
        return super(AccelerateMixin, self).evaluation_step(batch, training=training)

    def on_train_end(self, net, X=None, y=None, **kwargs):
        """skorch's end of accelerated training (every process waits for the others); the
        spread heads train again, and the data-parallel copy is let go."""
        super().on_train_end(net, X=X, y=y, **kwargs)
        self._end_training()

    def _end_training(self):
        """The spread heads train again; the data-parallel copy is let go."""
        training, self._training_ = getattr(self, "_training_", None), None
        for param in (training or {}).get("spread_heads", ()):
            param.requires_grad_(True)

    def _after_training(self, train, valid):
        """What follows training (the spreads, their calibration, the refit), every process
        drawing at random as process 0 does: the same on every process."""
        from accelerate.utils import synchronize_rng_states

        synchronize_rng_states(["torch"])
        super()._after_training(train, valid)

    # ------------------------------------------------------------------ the fitted model
    def to_estimator(self):
        """The fitted model as a :class:`~sklearn_gmoe.GMoERegressorClassifier`: the same
        parameters (``device="cpu"``), fitted attributes, network, optimizer state and
        history, without the accelerator. It predicts exactly as this one does, and is what
        :func:`~sklearn_gmoe.save`, :class:`~sklearn_gmoe.online.OnlinePredictor`,
        :func:`~sklearn_gmoe.export.export_onnx` and pickling take.

        Returns
        -------
        estimator : GMoERegressorClassifier
            A new, fitted estimator (it shares nothing with this one).
        """
        from copy import deepcopy

        check_is_fitted(self, "scaler_")
        params = {name: value for name, value in self.get_params(deep=False).items()
                  if name not in _LAUNCH_PARAMS and not name.startswith("_")}
        estimator = GMoERegressorClassifier(**{**params, "device": "cpu"})
        components = {f"{prefix}_" for prefix in self.prefixes_}
        for name, value in vars(self).items():
            if (name.endswith("_") and not name.startswith("_") and name not in components
                    and name not in _SKORCH_STATE):
                setattr(estimator, name, deepcopy(value))
        estimator.initialize()
        estimator.module_.load_state_dict(self.module_.state_dict())
        for param, fitted in zip(estimator.module_.parameters(), self.module_.parameters()):
            param.requires_grad_(fitted.requires_grad)
        estimator.optimizer_.load_state_dict(self.optimizer_.state_dict())
        estimator.history = deepcopy(self.history)
        return estimator

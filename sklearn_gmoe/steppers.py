"""The networks of :mod:`~sklearn_gmoe.network` evaluated one new frame at a time, as the
online predictor needs: the same function as the network's forward pass on the last ``window``
frames, with less work per frame.

:class:`WindowStepper` runs any network on a ring buffer of frames, where the network is (a
GPU too); :class:`GMoEStepper` runs the GMoE network's parts in their folded forms, frame by
frame (input projections computed once per frame, preallocated buffers), on the CPU whatever
the network's device: the folded forms are CPU copies.
"""

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch
from sklearn.ensemble import ExtraTreesClassifier, RandomForestClassifier
from sklearn.pipeline import Pipeline

from .network import GMoENetwork
from .preprocessing import WindowSummary

__all__ = ["WindowStepper", "GMoEStepper", "FoldedForest"]


class WindowStepper:
    """Runs a network on the last ``window`` standardized frames, one new frame at a time.

    The frames live in a ring buffer written twice (at ``i`` and ``i + window``), so the window
    in time order is always the contiguous slice ``frames[i + 1 : i + 1 + window]``: no copy and
    no allocation per frame. The buffers are torch tensors with numpy views of the same memory:
    numpy does the small element-wise work (less overhead per call), torch the matrix products.
    The ring buffer is on the CPU; each window goes to ``device`` (None: that of the module's
    parameters, where the estimator fitted it) and the outputs come back.

    A network whose :class:`~sklearn_gmoe.network.Gate` starts from a classifier needs
    ``gate_log_proba``:
    the classifier's action log-probabilities ``(1, horizon, n_classes)`` of the window
    ``(1, window, n_channels)``, called each frame; they go to the network with the window, as
    in the estimator's batch predictions.
    """

    def __init__(self, module, window, n_channels, device=None, gate_log_proba=None):
        self.window = window
        self.module = module
        self.gate_log_proba = gate_log_proba
        if device is None:
            device = next(module.parameters(), torch.empty(0)).device
        self.device = torch.device(device)
        self.frames = torch.zeros(2 * window, n_channels)
        self._frames = self.frames.numpy()
        self.position = -1  # ring index of the newest frame; -1 before the first

    def reset(self):
        self.position = -1

    def push(self, x):
        """Add a standardized frame ``x`` (n_channels,); return ``(proba, motion, variance)``
        of its window.

        ``proba`` is ``(horizon, n_classes)``, ``motion`` ``(horizon, n_targets)`` standardized,
        ``variance`` its variance (None without a spread), float32 arrays. The first frame after :meth:`reset` fills the whole window, as the
        estimators pad a recording's first windows with its earliest frame.
        """
        fill = self.position < 0
        self.position = 0 if fill else (self.position + 1) % self.window
        if fill:
            self._frames[:] = x
        else:
            self._frames[self.position] = x
            self._frames[self.position + self.window] = x
        self._store(fill)
        return self._forward(self.position + 1)

    def _store(self, fill):
        """Per-frame work on the newest frame, ``frames[position]``."""

    def prepare(self):
        """Work for the next frame that the frames so far allow: none here."""

    def _forward(self, start):
        self.module.eval()
        window = self.frames[None, start : start + self.window]
        if self.gate_log_proba is not None:  # the classifier's columns, on the last frame
            columns = torch.from_numpy(self.gate_log_proba(window.numpy())).reshape(1, 1, -1)
            window = torch.cat([window, columns.expand(1, self.window, -1)], dim=-1)
        out = self.module(window.to(self.device))
        variance = None if out.variance is None else out.variance[0].cpu().numpy()
        return out.log_proba[0].exp().cpu().numpy(), out.motion[0].cpu().numpy(), variance


class GMoEStepper(WindowStepper):
    """:class:`~sklearn_gmoe.network.GMoENetwork` run frame by frame, from its parts' folded
    forms (``fold`` of :class:`~sklearn_gmoe.network.Gate`,
    :class:`~sklearn_gmoe.network.Experts` and :class:`~sklearn_gmoe.network.LinearPath`).

    The same function, computed with less work and fewer operations per frame:

    - an expert's LSTM input projection of a frame does not depend on the frame's position in
      the window, so it is computed once, when the frame arrives, and kept in a ring buffer;
    - the parts' folded forms: batch normalizations folded into the dense layers that follow
      them, dropout dropped, the LSTM gates ordered so that one ``tanh`` gives them all;
    - the outputs go into preallocated buffers;
    - a residual network adds the last frame's targets, and the gate's linear path one product
      of the window (already contiguous in the ring buffer) with its weights;
    - the experts' linear path is split by frame: the newest frame's product is on the
      forecast's path; the older frames' (with the bias) are known once the previous forecast is
      out, and :meth:`prepare` starts them then, in a worker thread, so that they are done
      while the next frame comes (without it, :meth:`push` computes them itself; the result is
      the same to the bit). It does so when the path reads more frames than the gate and the
      experts: over 15 frames, 14/15 of the path's weights are then off the forecast's path;
    - with a spread, the experts' log-scales come from the same product as their forecasts (the
      two heads side by side), and :func:`~sklearn_gmoe.network.spread_variance` and
      :func:`~sklearn_gmoe.network.mixture_moments` are
      restated in numpy on preallocated buffers.

    The folded forms and the buffers are on the CPU, whatever the network's device (a network
    fitted on a GPU steps on the CPU, with the same weights).

    A gate that starts from a classifier calls it each frame on the current window
    (``gate_log_proba``, as in :class:`WindowStepper`), splits its probabilities evenly among
    each action's experts and adds the dense layers' corrections.

    :meth:`build` returns None for a network it does not know, or whose gate has no folded
    form (or is a classifier without ``gate_log_proba``), which then runs as it is
    (:class:`WindowStepper`).
    """

    @classmethod
    def build(cls, module, window, n_channels, gate_log_proba=None):
        if type(module) is not GMoENetwork:
            return None
        gate = module.gate.fold()
        if gate is None or (module.gate.n_classes is not None and gate_log_proba is None):
            return None
        return cls(module, window, n_channels, gate, gate_log_proba)

    def __init__(self, module, window, n_channels, gate, gate_log_proba=None):
        super().__init__(module, window, n_channels, device="cpu", gate_log_proba=gate_log_proba)
        # Each part's folded form (GMoENetwork's parts' fold), run below one frame at a time.
        self.gate, self.linear_gate = gate
        folded = module.experts.fold()
        self.w_ih, self.bias, self.w_hh = folded["w_ih"], folded["bias"], folded["w_hh"]
        self.head_weight, self.head_bias = folded["head_weight"], folded["head_bias"]
        self.n_experts, self.hidden = experts, hidden = module.n_experts, self.w_hh.shape[1]
        self.horizon, self.n_classes = module.horizon, module.n_classes
        self.spread = module.spread
        self._pending = None  # (process, ring end, future) of the worker's products (prepare)
        self.gate_out = [torch.empty(1, bias.shape[0]) for _, bias, _ in self.gate]
        self.targets = module.target_indices.cpu().numpy() if module.residual else None
        self.linear = None if module.linear is None else module.linear.fold()
        if self.linear is not None:
            self.shared = torch.empty(1, self.linear[1].shape[0])
            # The linear path split by frame: the newest frame's product on the forecast's
            # path, the older frames' (and the bias) computed for the next frame once a forecast
            # is out, in a worker thread (see prepare).
            weight, bias = self.linear
            self._n_older = module.linear_window - 1  # frames
            split = self._n_older * n_channels
            self._older_weight, self._newest_weight = weight[:split], weight[split:]
            self._older = bias.clone()[None]  # bias + the older frames' products
            # Worth a worker only for frames beyond the gate's and the experts' (measured: for 2
            # older frames of 3 the hand-off costs more than it saves).
            self._in_worker = module.linear_window > module.window
        if self.linear_gate is not None:
            self.gate_linear_out = torch.empty(1, self.linear_gate[1].shape[0])
        self.projections = torch.zeros(self.window, experts, 1, 4 * hidden)
        self.gates = torch.empty(experts, 1, 4 * hidden)
        self.state = torch.empty(experts, 1, hidden)  # h
        self.experts = torch.empty(experts, 1, self.head_weight.shape[-1])  # (and log-scales)
        shape = (experts, module.horizon, module.n_targets)
        outputs = self.experts.numpy().reshape(experts, -1)
        self._experts = outputs[:, : shape[1] * shape[2]].reshape(shape)
        self._weighted = np.empty(shape, np.float32)
        if self.spread is not None:
            self._log_scales = outputs[:, shape[1] * shape[2] :].reshape(shape)
            self._deviation = np.empty(shape, np.float32)
        self._gates, self._state = self.gates.numpy(), self.state.numpy()
        self._cell = np.empty((experts, 1, hidden), np.float32)
        self._product = np.empty_like(self._cell)
        # Views of the buffers, made once: indexing a tensor costs more than a list. The ring
        # holds the input window; the gate and the experts read its last ``module.window``
        # frames, the linear path its last ``module.linear_window``.
        window, self.net_window = self.window, module.window
        self._newest = [self.frames[k : k + 1] for k in range(window)]
        self._slots = [self.projections[k] for k in range(window)]

        def last(n):  # the last n frames of the window starting at each ring index, flattened
            return [self.frames[k + window - n : k + window].view(1, -1) for k in range(window + 1)]

        self._windows = last(self.net_window)

    def reset(self):
        self._wait()  # the worker reads the ring buffer, which the next frame fills
        super().reset()

    def prepare(self):
        """Start, in a worker thread, what the next frame's forecast needs of the frames so far:
        the linear path's products of its older frames, when it reads more frames than the
        gate and the experts. Optional: without it :meth:`push` computes them itself."""
        if self.linear is not None and self._in_worker and self.position >= 0:
            self._wait()
            end = self.position + self.window + 1  # after the newest frame
            self._pending = (os.getpid(), end, _worker().submit(self._older_products, end))

    def _wait(self):
        """Wait for the worker's products of the older frames, if any (in a process forked
        since, where no worker runs them, compute them)."""
        if self._pending is not None:
            process, end, future = self._pending
            self._pending = None
            if process == os.getpid():
                future.result()
            else:
                self._older_products(end)

    def _older_products(self, end):
        """``_older``: the bias plus the products of the linear path's older frames, the
        ``linear_window - 1`` frames of the ring buffer before index ``end``."""
        n = self._n_older
        if n:
            older = self.frames[end - n : end].view(1, -1)
            torch.addmm(self.linear[1], older, self._older_weight, out=self._older)

    def _store(self, fill):
        slot = self._slots[self.position]
        torch.addmm(self.bias, self._newest[self.position], self.w_ih, out=slot.view(1, -1))
        if fill:
            self.projections.copy_(slot.expand_as(self.projections))

    def _gate_weights(self, start):
        """The experts' weights ``(horizon, experts)`` of the window starting at ring index
        ``start``."""
        prior = None
        if self.gate_log_proba is not None:  # the classifier, split evenly among the experts
            log_proba = self.gate_log_proba(self._frames[None, start : start + self.window])
            prior = self.module.gate.expert_log_weights(torch.from_numpy(log_proba))[0]
        # The gate network: logits of the experts at each horizon step.
        x = self._windows[start]
        for (weight, bias, relu), out in zip(self.gate, self.gate_out):
            x = torch.addmm(bias, x, weight, out=out)
            if relu:
                x.relu_()
        if self.linear_gate is not None:
            x += torch.addmm(self.linear_gate[1], self._windows[start], self.linear_gate[0],
                             out=self.gate_linear_out)
        logits = x.view(self.horizon, self.n_experts)
        if prior is not None:  # the dense layers' corrections to the classifier's
            logits = logits + prior
        return torch.softmax(logits, dim=-1).numpy()

    def _forward(self, start):
        # Gate: mixture weights and actions.
        weights = self._gate_weights(start)
        proba = weights
        if self.n_experts > self.n_classes:  # an action's probability is that of its experts
            proba = weights.reshape(self.horizon, self.n_classes, -1).sum(-1)
        # Experts: LSTMs over the window from a zero state; the last state feeds the heads.
        hidden, g, c, h, product = self.hidden, self._gates, self._cell, self._state, self._product
        i, f, o, cell = (g[..., k * hidden : (k + 1) * hidden] for k in range(4))
        ifo = g[..., : 3 * hidden]
        first = start + self.window - self.net_window  # the experts' first frame
        for step in range(self.net_window):
            projection = self._slots[(first + step) % self.window]
            if step:
                torch.baddbmm(projection, self.state, self.w_hh, out=self.gates)
            else:  # zero initial state: the gates are the input projection
                self.gates.copy_(projection)
            np.tanh(g, out=g)
            ifo *= 0.5
            ifo += 0.5
            if step:
                c *= f
                c += np.multiply(i, cell, out=product)
            else:
                np.multiply(i, cell, out=c)
            np.multiply(o, np.tanh(c, out=h), out=h)
        torch.baddbmm(self.head_bias, self.state, self.head_weight, out=self.experts)
        experts, p = self._experts, weights.T[:, :, None]  # (experts, horizon, 1)
        motion = np.multiply(experts, p, out=self._weighted).sum(0)
        variance = None
        if self.spread is not None:  # mixture_moments, with the mean of the changes
            spread = np.multiply(self._log_scales, 2.0, out=self._weighted)
            np.exp(spread, out=spread)  # sigma_i^2, or b_i^2 for Laplace (variance 2 b_i^2)
            if self.spread == "laplace":
                spread *= 2.0
            deviation = np.subtract(experts, motion, out=self._deviation)
            np.square(deviation, out=deviation)
            deviation += spread
            deviation *= p
            variance = deviation.sum(0)
        if self.linear is not None:
            newest = start + self.window - 1
            if self._pending is None:  # not prepared (a recording's first frame, a short path)
                self._older_products(newest)
            else:
                self._wait()
            torch.addmm(self._older, self._newest[self.position], self._newest_weight,
                        out=self.shared)
            motion += self.shared.numpy().reshape(self.horizon, -1)
        if self.targets is not None:
            motion += self._frames[start + self.window - 1, self.targets]
        return proba, motion, variance


_WORKER = (None, None)  # (process id, executor): a forked process starts its own


def _worker():
    """The thread that computes the linear paths' products of the older frames."""
    global _WORKER
    if _WORKER[0] != os.getpid():
        _WORKER = (os.getpid(), ThreadPoolExecutor(max_workers=1, thread_name_prefix="gmoe-stepper"))
    return _WORKER[1]


class FoldedForest:
    """A fitted scikit-learn forest of classification trees (``ExtraTreesClassifier``,
    ``RandomForestClassifier``; one output or several), optionally after a
    :class:`~sklearn_gmoe.preprocessing.WindowSummary` in a Pipeline, for one window at a time:
    the classifier gate of the online predictor.

    The forest's ``predict_proba`` costs milliseconds for one sample (its checks and a call
    per tree); here every tree descends at once, one level per step, through arrays of all
    their nodes (a leaf leads to itself), and the probabilities are the mean of the leaves'
    as scikit-learn computes them: the same to float32 rounding. The summary is computed in
    numpy, as :meth:`~sklearn_gmoe.preprocessing.WindowSummary.transform` does.

    :meth:`build` returns None for any other classifier (the online predictor then calls its
    ``predict_proba``).
    """

    @classmethod
    def build(cls, classifier):
        summary = None
        if isinstance(classifier, Pipeline):
            steps = [step for _, step in classifier.steps if step != "passthrough"]
            if len(steps) == 2 and type(steps[0]) is WindowSummary:
                summary, classifier = steps[0], steps[1]
            elif len(steps) == 1:
                classifier = steps[0]
            else:
                return None
        if type(classifier) not in (ExtraTreesClassifier, RandomForestClassifier):
            return None
        return cls(classifier, summary)

    def __init__(self, forest, summary=None):
        self.summary = summary
        self.classes_ = forest.classes_
        self.n_outputs = forest.n_outputs_
        self.n_classes = np.atleast_1d(forest.n_classes_)
        trees = [estimator.tree_ for estimator in forest.estimators_]
        n_nodes = max(tree.node_count for tree in trees)
        self.n_trees, self.depth = len(trees), max(tree.max_depth for tree in trees)
        total = self.n_trees * n_nodes
        # flat arrays over every tree's nodes: tree k's node i at k * n_nodes + i
        self.left = np.arange(total)  # padding and leaves lead to themselves
        self.right = np.arange(total)
        self.feature = np.zeros(total, np.intp)
        self.threshold = np.full(total, np.inf)
        leaves, values = [], []
        for k, tree in enumerate(trees):
            offset = k * n_nodes
            split = tree.children_left >= 0
            nodes = offset + np.flatnonzero(split)
            self.left[nodes] = offset + tree.children_left[split]
            self.right[nodes] = offset + tree.children_right[split]
            self.feature[nodes] = tree.feature[split]
            self.threshold[nodes] = tree.threshold[split]
            leaves.append(offset + np.flatnonzero(~split))
            values.append(tree.value[~split])
        leaves = np.concatenate(leaves)
        # the leaves' probabilities (n_leaves, outputs, classes), as each tree predicts them
        value = np.concatenate(values).astype(np.float64)
        total_value = value.sum(-1, keepdims=True)
        self.value = (value / np.where(total_value > 0, total_value, 1.0)).astype(np.float32)
        self.leaf = np.zeros(total, np.intp)
        self.leaf[leaves] = np.arange(len(leaves))
        self.is_leaf = self.left == np.arange(total)  # leaves and padding lead to themselves
        self._roots = np.arange(self.n_trees) * n_nodes
        # mapped_proba: each output's probability j goes to the column of its class code
        classes = self.classes_ if self.n_outputs > 1 else [self.classes_]
        self._scatter = None
        if all(np.asarray(c).dtype.kind in "iu" for c in classes):
            self._scatter = tuple(np.concatenate(parts) for parts in zip(*[
                (np.full(len(c), k), np.arange(len(c)), np.asarray(c, np.intp))
                for k, c in enumerate(classes)]))

    def _features(self, window):
        if self.summary is None:
            return window
        return self.summary.summarize(window.reshape(1, -1, self.summary.n_channels))[0]

    def _proba(self, X):
        """The mean of the trees' leaves for the one row of ``X``: ``(outputs, classes)``."""
        x = self._features(np.asarray(X, dtype=np.float64)[0]).astype(np.float32).astype(np.float64)
        node = self._roots
        for level in range(self.depth):
            node = np.where(x[self.feature[node]] <= self.threshold[node], self.left[node], self.right[node])
            # most windows reach every tree's leaf well before the deepest (on 20 HAPT people:
            # 21 levels of 35 in the median); a look every 4 levels costs less than it saves
            if level % 4 == 3 and self.is_leaf[node].all():
                break
        return self.value[self.leaf[node]].mean(axis=0, dtype=np.float64)

    def predict_proba(self, X):
        """The forest's probabilities of the one row of ``X`` ``(1, n_features)``: as
        ``predict_proba`` gives them, one array ``(1, n_classes)`` per output (a list with
        several outputs)."""
        proba = self._proba(X)
        out = [proba[k : k + 1, : self.n_classes[k]] for k in range(self.n_outputs)]
        return out if self.n_outputs > 1 else out[0]

    def mapped_proba(self, X, n_classes):
        """:meth:`predict_proba` of the one row of ``X`` as one array ``(outputs, n_classes)``
        whose column ``c`` is class ``c`` (classes that are integer codes below ``n_classes``;
        a class an output lacks: 0); None for other classes."""
        if self._scatter is None:
            return None
        outputs, positions, codes = self._scatter
        out = np.zeros((self.n_outputs, n_classes))
        out[outputs, codes] = self._proba(X)[outputs, positions]
        return out

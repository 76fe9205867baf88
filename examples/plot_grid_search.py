"""
Grid search, and whether it can tell its settings apart
=======================================================

This example searches two parameters of the GMoE with scikit-learn's
:class:`~sklearn.model_selection.GridSearchCV`, on an estimator that normalizes the shoe
wrenches by the body weight inside, as the paper does, and scores every setting with the paper's
metrics (:data:`sklearn_gmoe.metrics.SCORERS`). Then it checks what a search ranking alone does
not say: whether the settings score apart by more than the noise of the seed.

A search ranks its settings and refits a "best" even when they all score within seed noise
(the same setting, fitted with another ``random_state``, moving the score as much): such a
search cannot tell its settings apart. To check it, score the best setting with two more seeds
on the same folds and compare the range of the scores across the seeds with the range across
each parameter's values (``benchmarks/search.py`` prints that table for any grid).

With a single recording, the folds must respect time: a
:class:`~sklearn.model_selection.TimeSeriesSplit` trains on the first part of the recording and
tests on the block that follows.

The example is **scaled down** to run in seconds: a 100 s recording, a 2 x 2 grid, 2 splits,
and a small network (gate 64 - 32, experts of 16 LSTM units) trained for 3 epochs. The
estimator's defaults (gate 1024 - 512, experts of 78 units, up to 40 epochs) have the paper's
sizes, but the default GMoE is not the paper's network (its experts correct a ridge regression,
from a window of 3 frames, trained on the absolute error): that is
``GMoERegressorClassifier(**PAPER_GMOE)``. At full size, each fit on 8 minutes of data takes
minutes.
"""

# %%
# Data and estimator
# ------------------
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV, TimeSeriesSplit

from sklearn_gmoe import GMoERegressorClassifier
from sklearn_gmoe.datasets import make_recording
from sklearn_gmoe.metrics import SCORERS

mass = 79.0
X, y = make_recording(duration=100.0, mass=mass, random_state=5)

est = GMoERegressorClassifier(
    body_mass=mass,  # the shoe wrenches per body weight inside; forecasts in N and N m
    gate_hidden=(64, 32),
    expert_hidden=16,
    lr=3e-3,
    batch_size=64,
    max_epochs=3,
    random_state=0,
)
est

# %%
# Search
# ------
# ``SCORERS`` holds the three columns of the paper's Table I: ``accuracy`` (of the actions over
# the horizon), ``neg_mae`` and ``neg_total_loss`` (negated: greater is better). ``refit``
# names the metric that chooses ``best_estimator_``.
#
# The grid: ``window``, the frames the gate, the experts and the linear paths read (1 or the
# default 3), and ``linear_gate``, the gate's linear path: a logistic regression of the window
# that the gate's dense layers correct (``"logistic"``, the default) or none, the dense layers
# alone as in the paper (``None``).
#
# Every action should appear in every training part of the split (``evaluate`` counts actions
# never seen in ``fit`` as errors, with a warning); this recording has all four in its first
# third.
cv = TimeSeriesSplit(2)
grid = {"window": [1, 3], "linear_gate": [None, "logistic"]}
search = GridSearchCV(est, grid, scoring=SCORERS, refit="neg_mae", cv=cv)
search.fit(X, y)
print("best:", search.best_params_)

# %%
# The results, one row per setting:
results = pd.DataFrame(search.cv_results_)
results = results.rename(columns=lambda c: c.replace("param_", ""))
results["linear_gate"] = results["linear_gate"].map(str)  # None as a label
columns = ["window", "linear_gate", "mean_test_accuracy", "mean_test_neg_mae",
           "rank_test_neg_mae", "mean_fit_time"]
results[columns].round(4)

# %%
# Seed noise
# ----------
# The same search over ``random_state`` alone scores the best setting with two more seeds on
# the same folds. A parameter tells its values apart when the range of the score across them
# (the other parameter at its best value) exceeds the range across the three seeds.
seeds = GridSearchCV(clone(est).set_params(**search.best_params_), {"random_state": [1, 2]},
                     scoring=SCORERS, refit=False, cv=cv).fit(X, y)


def print_spread(search, seeds, metric):
    """Per searched parameter, the range of ``metric`` across its values (the others at the
    best setting) beside its range across the seeds of the best setting."""
    best, params = search.best_params_, search.cv_results_["params"]
    scores = search.cv_results_[f"mean_test_{metric}"]
    by_seed = [scores[search.best_index_], *seeds.cv_results_[f"mean_test_{metric}"]]
    seed_range = np.ptp(by_seed)
    for name in best:
        same = [i for i, p in enumerate(params)
                if all(p[k] == v for k, v in best.items() if k != name)]
        value_range = np.ptp(scores[same])
        verdict = "moves the score" if value_range > seed_range else "cannot tell apart"
        print(f"{metric} {name}: score range {value_range:.4f} across values | seed range "
              f"{seed_range:.4f} across {len(by_seed)} seeds -> {verdict}")


print_spread(search, seeds, "neg_mae")
print_spread(search, seeds, "accuracy")

# %%
# Both parameters move both scores beyond the seed range: the window most the MAE, the
# gate's logistic path most the accuracy (the dense layers alone learn the actions poorly in 3
# epochs). The paper's loss gains do not, on this data and at this scale (the loss is
# ``b1 L1 + b2 L2``: the cross-entropy of the actions and the error of the motion): a search of
# ``b1`` 0.02 / 1 by ``b2`` 0.2 / 5 scores all four settings the same to 4 decimals, inside
# the seed range, and its "best" is a draw. In these few epochs the network corrects the
# linear paths little, and the gains only weigh the network's loss (with Adam, whose steps do
# not depend on the scale of a gradient, ``b2`` alone changes the experts little at any length
# of training).
#
# Accuracy and MAE for each setting:
fig, axes = plt.subplots(1, 2, figsize=(8, 3.2), layout="constrained")
for ax, metric, label in [
    (axes[0], "mean_test_accuracy", "action accuracy"),
    (axes[1], "mean_test_neg_mae", "MAE"),
]:
    table = results.pivot(index="window", columns="linear_gate", values=metric)
    values = table.to_numpy() if metric.endswith("accuracy") else -table.to_numpy()
    image = ax.imshow(values, cmap="Blues" if metric.endswith("accuracy") else "Blues_r")
    for (i, j), value in pd.DataFrame(values).stack().items():
        dark = image.norm(value) > 0.5 if metric.endswith("accuracy") else image.norm(value) < 0.5
        ax.text(j, i, f"{value:.4f}", ha="center", va="center", color="w" if dark else "k")
    ax.set_xticks(range(len(table.columns)), table.columns)
    ax.set_yticks(range(len(table.index)), table.index)
    ax.set_xlabel("linear_gate")
    ax.set_ylabel("window")
    ax.set_title(label)
    fig.colorbar(image, ax=ax, shrink=0.8)
plt.show()

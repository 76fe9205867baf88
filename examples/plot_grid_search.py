"""
Grid search over the loss gains b1 and b2
=========================================

The GMoE loss is ``b1 L1 + b2 L2``: ``L1`` the cross-entropy of the actions, ``L2`` the error
of the motion (the absolute error for the default GMoE, ``motion_loss="l1"``; the paper's mean
squared error with ``motion_loss="mse"``, as in ``PAPER_GMOE``). This example searches the two gains with scikit-learn's
:class:`~sklearn.model_selection.GridSearchCV` on an estimator that normalizes the shoe
wrenches by the body weight inside, as the paper does, and scores every setting with the paper's
metrics (:data:`sklearn_gmoe.metrics.SCORERS`).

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
import pandas as pd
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
# names the metric that chooses ``best_estimator_``. The total loss (the paper's: ``b1`` x
# cross-entropy + ``b2`` x MSE, whatever error the network trained on) depends on ``b1`` and
# ``b2`` themselves, so it does not compare settings of the gains: choose on accuracy and MAE.
#
# Every action should appear in every training part of the split (``evaluate`` counts actions
# never seen in ``fit`` as errors, with a warning); this recording has all four in its first
# third.
grid = {"b1": [0.02, 1.0], "b2": [0.2, 5.0]}
search = GridSearchCV(est, grid, scoring=SCORERS, refit="neg_mae", cv=TimeSeriesSplit(2))
search.fit(X, y)
print("best:", search.best_params_)

# %%
# The results, one row per setting:
results = pd.DataFrame(search.cv_results_)
results = results.rename(columns=lambda c: c.replace("param_", ""))
columns = ["b1", "b2", "mean_test_accuracy", "mean_test_neg_mae", "mean_test_neg_total_loss",
           "rank_test_neg_mae", "mean_fit_time"]
results[columns].round(3)

# %%
# Accuracy and MAE for each setting. The experts learn only from ``L2`` and Adam's updates do
# not depend on the scale of a gradient, so ``b2`` alone changes the experts little. The gate
# learns from both terms, and the ratio ``b1 / b2`` sets which one it follows: with ``b1``
# small against ``b2``, the action accuracy drops. Following the paper's advice, tune ``b1``
# first, until the classification converges, then ``b2``; on real data, search each on a finer
# (logarithmic) grid.
fig, axes = plt.subplots(1, 2, figsize=(8, 3.2), layout="constrained")
for ax, metric, label in [
    (axes[0], "mean_test_accuracy", "action accuracy"),
    (axes[1], "mean_test_neg_mae", "MAE (standardized)"),
]:
    table = results.pivot(index="b1", columns="b2", values=metric)
    values = table.to_numpy() if metric.endswith("accuracy") else -table.to_numpy()
    image = ax.imshow(values, cmap="Blues" if metric.endswith("accuracy") else "Blues_r")
    for (i, j), value in pd.DataFrame(values).stack().items():
        dark = image.norm(value) > 0.5 if metric.endswith("accuracy") else image.norm(value) < 0.5
        text = f"{value:.3f}" if metric.endswith("accuracy") else f"{value:.4f}"
        ax.text(j, i, text, ha="center", va="center", color="w" if dark else "k")
    ax.set_xticks(range(len(table.columns)), table.columns)
    ax.set_yticks(range(len(table.index)), table.index)
    ax.set_xlabel("b2")
    ax.set_ylabel("b1")
    ax.set_title(label)
    fig.colorbar(image, ax=ax, shrink=0.8)
plt.show()

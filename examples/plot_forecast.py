"""
Forecast of knee motion, ground force and next action
=====================================================

Fit a Guided Mixture of Experts on a synthetic recording of a person walking in a room, then,
on the held-out end of the recording, compare its forecasts with the measurement: the right
knee flexion angle, the vertical ground reaction force under the left shoe, and the
probabilities of the next action (the quantities of the paper's Fig. 5).

The estimator is the package's default GMoE, which is not the paper's network: its experts
forecast the change from the last frame on top of a ridge regression, from a window of 3 frames
(0.12 s, the paper's is 5), trained on the absolute error and stopped early on the validation
MAE. ``GMoERegressorClassifier(**PAPER_GMOE)`` is the paper's network and training.

The example is **scaled down** to run in seconds: two minutes of training data instead of
eight, a gate of 128 - 64 units instead of 1024 - 512, experts of 32 LSTM units instead of 78,
and at most 8 epochs (instead of 40; early stopping stays on) with a larger learning rate of
the experts and larger batches (3e-3 and 64 instead of the default 1e-4 and 32). Horizon (25
frames, 1 s), inputs (144 channels) and targets (66 angles and 12 wrenches) are the paper's.
"""

# %%
# Data
# ----
# :func:`~sklearn_gmoe.datasets.make_recording` synthesizes the 144 channels of the paper's
# sensor stack at 25 Hz, with the actions walking, rotating, standing and none. As in the paper,
# the recording is split in time: the first two minutes train, the last 40 s test.
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from sklearn_gmoe import GMoERegressorClassifier
from sklearn_gmoe.channels import LEFT_SHOE_VERTICAL_FORCE, RIGHT_KNEE_FLEXION
from sklearn_gmoe.datasets import make_recording

X, y = make_recording(duration=160.0, random_state=0)
n_train = 120 * 25
X_train, y_train = X.iloc[:n_train], y.iloc[:n_train]
X_test, y_test = X.iloc[n_train:], y.iloc[n_train:]
print(X_train.shape, y_train.value_counts().to_dict())

# %%
# Fit
# ---
# The motion targets are the paper's 78 channels: joint angles and shoe wrenches. The last 20 %
# of the training frames are held out for early stopping. ``history_`` records the losses the
# network trains on: ``valid_loss`` is ``b1`` x cross-entropy + ``b2`` x the absolute error
# (the default ``motion_loss="l1"``), while ``evaluate`` below reports the paper's total loss,
# with the MSE.
est = GMoERegressorClassifier(
    gate_hidden=(128, 64),
    expert_hidden=32,
    lr=3e-3,
    batch_size=64,
    max_epochs=8,
    random_state=0,
)
est.fit(X_train, y_train)
print(f"{est.n_parameters_} trainable parameters")
columns = ["epoch", "train_loss", "valid_loss", "valid_accuracy", "valid_mae"]
pd.DataFrame(est.history_[:, columns], columns=columns).round(3)

# %%
# The paper's test metrics (Table I), on the frames of the test recording that have a full
# window and a full horizon; the motion errors are in SDs of the frames given to ``fit``
# (``est.error_scale_``), the unit of every error the package reports.
metrics = est.evaluate(X_test, y_test)
print({name: round(value, 3) for name, value in metrics.items()})

# %%
# Forecasts against the measurement
# ---------------------------------
# ``predict(X)[t, k]`` forecasts frame ``t + k + 1`` and ``predict_proba(X)[t]`` is the
# probability of the action at frame ``t + 1``. To draw a forecast ``k`` steps ahead at the
# time it is about, shift it by ``k + 1`` frames. The thin dotted curves are complete 1 s
# forecasts made once a second, as the small circles of the paper's figure.
motion = est.predict(X_test)
proba = est.predict_proba(X_test)
time = X_test.index.to_numpy()
dt = time[1] - time[0]
knee = list(est.target_names_).index(RIGHT_KNEE_FLEXION)
force = list(est.target_names_).index(LEFT_SHOE_VERTICAL_FORCE)
shown = time < time[0] + 30.0
colors = dict(zip(est.classes_, ["black", "tab:blue", "tab:red", "tab:green"]))

fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True, layout="constrained")

ax = axes[0]
for i, action in enumerate(est.classes_):
    ax.plot(time[shown] + dt, proba[shown, i], color=colors[action], lw=1, label=action)
    annotated = (y_test.to_numpy() == action) & shown
    ax.fill_between(time, 1.02, 1.1, where=annotated, color=colors[action], step="mid")
ax.set_ylabel("P(next action)")
ax.set_ylim(0, 1.12)
ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1), fontsize="small")
ax.set_title("Next-action probabilities (band on top: annotation)")

for ax, channel, scale, unit in [
    (axes[1], knee, np.rad2deg(1.0), "deg"),
    (axes[2], force, 1.0, "N"),
]:
    name = est.target_names_[channel]
    ax.plot(time[shown], X_test[name].to_numpy()[shown] * scale, color="0.3", lw=2,
            label="measured")
    for k, color in [(4, "tab:orange"), (24, "tab:purple")]:
        ax.plot(time[shown] + (k + 1) * dt, motion[shown, k, channel] * scale, color=color,
                lw=1, label=f"forecast {(k + 1) * dt:.1f} s ahead")
    for j, t in enumerate(np.flatnonzero(shown)[::25]):
        ax.plot(time[t] + dt * np.arange(1, est.horizon + 1), motion[t, :, channel] * scale,
                ":", color="tab:cyan", lw=1.2, label="1 s forecasts" if j == 0 else None)
    ax.set_ylabel(f"{name} ({unit})")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1), fontsize="small")
axes[1].set_title("Right knee flexion")
axes[2].set_title("Left shoe vertical force")
axes[2].set_xlabel("time (s)")
plt.show()

# %%
# Error over the horizon
# ----------------------
# ``evaluate(..., per_step=True)`` returns every metric per horizon step: the further ahead,
# the larger the motion error and the lower the action accuracy.
per_step = est.evaluate(X_test, y_test, per_step=True)
ahead = dt * np.arange(1, est.horizon + 1)

fig, ax = plt.subplots(figsize=(6, 3.5), layout="constrained")
ax.plot(ahead, per_step["mae"], "o-", color="tab:purple", label="MAE (SDs of the fit frames)")
ax.set_xlabel("time ahead (s)")
ax.set_ylabel("MAE (SDs of the fit frames)")
ax2 = ax.twinx()
ax2.plot(ahead, per_step["accuracy"], "s-", color="tab:green", label="action accuracy")
ax2.set_ylabel("action accuracy")
fig.legend(loc="upper center", ncol=2, fontsize="small")
plt.show()

# %%
# The paper's figures
# -------------------
# :mod:`sklearn_gmoe.plotting` draws the paper's figures for a fitted model: the training
# curves of Fig. 4 from ``history_``, and the snapshots of Fig. 5: at a few instants around a
# change of action, the probabilities and the channels estimated up to that instant (lines)
# and forecast from it over the next second (circles).
from sklearn_gmoe.plotting import plot_history, plot_snapshot

fig = plot_history(est)
plt.show()

# %%
fig = plot_snapshot(est, X_test, y_test)
plt.show()

"""
Loading logs of the paper's sensor stack
========================================

Read logs written by the paper's pipeline (Xsens suit through inverse kinematics and iFeel
sensorized shoes, 25 Hz) with :func:`~sklearn_gmoe.datasets.load_recording`, look at them, and
forecast the motion of one session with a model trained on the other.

The two sample logs (a lifting task, 52 s and 97 s) are not part of the repository: they are
read from ``shared/data`` next to the repository's folder. When they are absent, the example
says so and writes two synthetic recordings in the same format instead, so that every step
still runs.

The model is **scaled down** to run in seconds (gate 64 - 32, experts of 16 LSTM units,
5 epochs); otherwise it is the package's default GMoE, which is not the paper's network (its
experts correct a ridge regression, from a window of 3 frames, trained on the absolute error):
``GMoERegressorClassifier(**PAPER_GMOE)`` is the paper's network and training.
"""

# %%
# Finding the logs
# ----------------
# The data folder is resolved from the location of this script. Sphinx-Gallery runs examples
# without ``__file__`` but from their own folder, so the working directory stands in for it.
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from sklearn_gmoe import GMoERegressorClassifier
from sklearn_gmoe.channels import (
    ANGLES,
    LEFT_KNEE_FLEXION,
    LEFT_SHOE_VERTICAL_FORCE,
    RIGHT_KNEE_FLEXION,
    RIGHT_SHOE_VERTICAL_FORCE,
)
from sklearn_gmoe.datasets import load_recording, make_recording

try:
    examples_dir = Path(__file__).resolve().parent
except NameError:  # run by Sphinx-Gallery, in a notebook or interactively
    examples_dir = Path.cwd()
data_dir = examples_dir.parent.parent / "shared" / "data"

logs = sorted(data_dir.glob("*_25hz.txt"))
synthetic = None
if logs:
    print(f"Reading {len(logs)} logs from {data_dir}")
else:
    print(f"No logs in {data_dir}: writing two synthetic recordings in the same format instead.")
    synthetic = tempfile.TemporaryDirectory()
    for seed, duration in [(3, 50.0), (4, 95.0)]:
        X_syn, y_syn = make_recording(duration=duration, random_state=seed)
        log = X_syn.assign(label=y_syn).reset_index()
        log["time"] += 1650358555.0  # the logs carry epoch seconds
        path = Path(synthetic.name) / f"synthetic_{seed}_25hz.txt"
        log.to_csv(path, sep=" ", index=False)
        logs.append(path)

# %%
# The file format
# ---------------
# Space-separated, one header row: ``time`` in epoch seconds, 66 joint angles ``*_val`` (rad),
# 66 joint velocities ``*_vel`` (rad/s), 12 shoe wrench channels (N, N m) and ``label``.
with open(logs[0]) as file:
    header = file.readline().split()
    first = file.readline().split()
print(len(header), "columns:", header[:3], "...", header[-13:])
print("first row:", first[:3], "...", first[-3:])

# %%
# Loading
# -------
# ``load_recording`` returns the 144 channels in the order of
# :data:`~sklearn_gmoe.channels.CHANNELS`, indexed by seconds from the first frame, and the
# labels as strings: the label ``None`` (other actions) is a class, kept as ``"None"``.
recordings = {path.stem: load_recording(path) for path in logs}

# %%
# Joint angles from the inverse kinematics can come out shifted by a full turn: in the longer
# lifting log, two axes of the left knee sit near -2 pi and +2 pi rad instead of near 0. The
# model would see them as huge excursions in another session, so ``load_recording`` brings
# every angle channel to one turn (``wrap_angles=True``, the default): the medians of the
# channels it shifted, in the file and as loaded.
for path in logs:
    raw, _ = load_recording(path, wrap_angles=False)
    X = recordings[path.stem][0]
    shifted = [c for c in ANGLES if abs(raw[c].median() - X[c].median()) > np.pi]
    print(f"{path.stem}: {len(shifted)} angle channel(s) a turn off in the file")
    for c in shifted:
        print(f"  {c}: median {raw[c].median():+.2f} rad in the file, "
              f"{X[c].median():+.2f} rad as loaded")

if synthetic is not None:
    synthetic.cleanup()

# %%
# The sessions:
pd.DataFrame(
    {
        name: {
            "frames": len(X),
            "duration (s)": round(X.index[-1], 1),
            "actions": y.nunique(),
            "'None' frames": int((y == "None").sum()),
        }
        for name, (X, y) in recordings.items()
    }
).T

# %%
# Knee flexion and vertical shoe forces of the longest session, with its annotation. In the
# lifting logs each action is one block, in a fixed order: a split in time puts different
# actions in training and test, so these logs serve to check motion forecasts, not action
# accuracy.
name = max(recordings, key=lambda key: len(recordings[key][0]))
X, y = recordings[name]
time = X.index.to_numpy()
blocks = (y != y.shift()).cumsum().to_numpy()
palette = plt.get_cmap("tab20").colors
actions = list(dict.fromkeys(y))

fig, axes = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True, layout="constrained")
axes[0].plot(time, np.rad2deg(X[RIGHT_KNEE_FLEXION]), label="right knee")
axes[0].plot(time, np.rad2deg(X[LEFT_KNEE_FLEXION]), label="left knee")
axes[0].set_ylabel("knee flexion (deg)")
axes[1].plot(time, X[LEFT_SHOE_VERTICAL_FORCE], label="left shoe")
axes[1].plot(time, X[RIGHT_SHOE_VERTICAL_FORCE], label="right shoe")
axes[1].set_ylabel("vertical force (N)")
axes[1].set_xlabel("time (s)")
for block in np.unique(blocks):
    start, stop = time[blocks == block][[0, -1]]
    action = y[blocks == block].iloc[0]
    color = palette[actions.index(action) % len(palette)]
    for ax in axes:
        ax.axvspan(start, stop, color=color, alpha=0.25, lw=0)
    axes[0].text((start + stop) / 2, 1.02, action, rotation=60, fontsize="x-small",
                 transform=axes[0].get_xaxis_transform(), ha="left", va="bottom")
for ax in axes:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1), fontsize="small")
plt.show()

# %%
# Forecasting another session
# ---------------------------
# Train on the longest session and forecast the motion of the other one. The motion errors of
# ``evaluate`` are in standard deviations of each channel over the frames given to ``fit``
# (those of the training session). The small network, trained for a few epochs on 97 s, only
# roughly follows the knee; the paper trains the full network on 8 minutes.
others = [key for key in recordings if key != name]
X_other, y_other = recordings[others[0]]

est = GMoERegressorClassifier(
    gate_hidden=(64, 32),
    expert_hidden=16,
    lr=3e-3,
    batch_size=64,
    max_epochs=5,
    random_state=0,
)
est.fit(X, y)
per_step = est.evaluate(X_other, y_other, per_step=True)
print(f"trained on {name}, forecasting {others[0]}")
print("motion MAE (SDs of the fit frames) 0.2 s ahead: %.3f, 1 s ahead: %.3f"
      % (per_step["mae"][4], per_step["mae"][-1]))

# %%
# The right knee flexion of the other session against the forecasts made 0.2 s and 1 s
# earlier (``predict(X)[t, k]`` is the forecast of frame ``t + k + 1``).
motion = est.predict(X_other)
knee = list(est.target_names_).index(RIGHT_KNEE_FLEXION)
time_other = X_other.index.to_numpy()
dt = time_other[1] - time_other[0]

fig, ax = plt.subplots(figsize=(10, 3.5), layout="constrained")
ax.plot(time_other, np.rad2deg(X_other[RIGHT_KNEE_FLEXION]), color="0.3", lw=2,
        label="measured")
for k, color in [(4, "tab:orange"), (24, "tab:purple")]:
    ax.plot(time_other + (k + 1) * dt, np.rad2deg(motion[:, k, knee]), color=color, lw=1,
            label=f"forecast {(k + 1) * dt:.1f} s ahead")
ax.set_xlabel("time (s)")
ax.set_ylabel("right knee flexion (deg)")
ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1), fontsize="small")
plt.show()

"""
Cross-validation over recordings with groups
============================================

Frames 40 ms apart are nearly identical, so a shuffled K-fold would test on near copies of the
training frames. With several recordings, hold out whole recordings:
:class:`~sklearn.model_selection.GroupKFold` over the recording of each frame. The same
``groups`` must also reach the estimator's ``fit`` and ``score``, so that no input window and no
forecast target crosses from one recording into the next; scikit-learn's metadata routing
passes them on.

The example is **scaled down** to run in seconds: four synthetic recordings of 40 s (the paper
has under 8 minutes of one subject), a small network (gate 64 - 32, experts of 16 LSTM units)
and 4 epochs. The estimator is otherwise the package's default GMoE, which is not the paper's
network (its experts correct a ridge regression, from a window of 3 frames, trained on the
absolute error); ``GMoERegressorClassifier(**PAPER_GMOE)`` is the paper's network and training.
"""

# %%
# Four recordings, four subjects
# ------------------------------
# Each recording comes from a subject of a different body mass. The shoe forces scale with the
# mass, so each frame carries its subject's body mass in a ``body_mass`` channel and the
# estimator divides the wrenches by it (``body_mass="body_mass"``), as the paper normalizes
# them; its forecasts come back in N and N m.
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import sklearn
from sklearn.model_selection import GroupKFold, cross_validate

from sklearn_gmoe import GMoERegressorClassifier
from sklearn_gmoe.datasets import make_recording, stack_recordings

masses = [62.0, 71.0, 79.0, 93.0]
recordings = []
for subject, mass in enumerate(masses):
    X_rec, y_rec = make_recording(duration=40.0, mass=mass, random_state=10 + subject)
    recordings.append((X_rec.assign(body_mass=mass), y_rec))
# groups: the recording (0 to 3) of each frame; rows numbered 0, 1, ... across the four
X, y, groups = stack_recordings(recordings, ignore_index=True)
print(X.shape, "frames from", len(masses), "recordings")
pd.crosstab(groups, y).rename_axis(index="recording", columns="action")

# %%
# Routing ``groups``
# ------------------
# With metadata routing on, the estimator asks for ``groups`` in ``fit`` and ``score``, and
# ``cross_validate(..., params={"groups": groups})`` hands the rows of each fold to both, as
# well as all of them to the splitter. (Without routing, ``groups`` would reach the splitter
# only, and ``fit`` would treat the training recordings as one.)
sklearn.set_config(enable_metadata_routing=True)

est = GMoERegressorClassifier(
    body_mass="body_mass",
    gate_hidden=(64, 32),
    expert_hidden=16,
    lr=3e-3,
    batch_size=64,
    max_epochs=4,
    random_state=0,
)
est.set_fit_request(groups=True).set_score_request(groups=True)

cv = GroupKFold(n_splits=len(masses))
scores = cross_validate(
    est, X, y, cv=cv, params={"groups": groups}, return_estimator=True, return_indices=True
)

# %%
# Results per held-out recording
# ------------------------------
# ``test_score`` is the estimator's ``score``: the accuracy of the next frame's action. For the
# paper's metrics (Table I), evaluate each fold's model on its held-out recording (its
# ``mse`` and ``total_loss`` use the squared error, whatever error the network trained on).
rows = []
for fold, (model, test) in enumerate(zip(scores["estimator"], scores["indices"]["test"])):
    (recording,) = np.unique(groups[test])  # one recording per fold here
    metrics = model.evaluate(X.iloc[test], y.iloc[test], groups=groups[test])
    rows.append({"held-out recording": recording, "mass (kg)": masses[recording],
                 "next-action accuracy": scores["test_score"][fold], **metrics})
results = pd.DataFrame(rows).sort_values("held-out recording").set_index("held-out recording")
results.round(3)

# %%
# The motion error on a held-out recording is larger than on the held-out end of a training
# recording (compare the first example): each recording draws its own cadence, gait amplitudes
# and posture, as different subjects and sessions do. That is the error cross-validation over
# recordings measures, and the one that matters for a new user of the model.
fig, ax = plt.subplots(figsize=(6, 3.5), layout="constrained")
positions = np.arange(len(results))
ax.bar(positions - 0.2, results["next-action accuracy"], width=0.4, label="next-action accuracy")
ax.bar(positions + 0.2, results["accuracy"], width=0.4, label="accuracy over 1 s horizon")
ax.set_xticks(positions, [f"rec. {i}\n{m:.0f} kg" for i, m in results["mass (kg)"].items()])
ax.set_xlabel("held-out recording")
ax.set_ylabel("accuracy")
ax.set_ylim(0, 1)
ax.legend(loc="lower right", fontsize="small")
plt.show()

# %%
# Routing stays on for the rest of this Python session; switch it off again for the other
# examples.
sklearn.set_config(enable_metadata_routing=False)

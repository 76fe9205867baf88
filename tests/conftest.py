"""Test-wide settings."""

import matplotlib
import torch

# The tests train tiny networks, for which one thread is fastest and is immune to the
# oversubscription of a busy 2-core CI machine.
torch.set_num_threads(1)
matplotlib.use("Agg")

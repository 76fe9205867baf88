"""sklearn-gmoe: the Guided Mixture of Experts of Darvish, Ivaldi and Pucci (Humanoids 2022).

Forecast, from wearable-sensor frames, what a person will do next (actions) and how they will
move and push on the ground (joint motion and shoe wrenches) over the next second, with
scikit-learn estimators.
"""

from .estimator import GMoERegressorClassifier, LSTMRegressorClassifier

__all__ = ["GMoERegressorClassifier", "LSTMRegressorClassifier"]
__version__ = "0.1.0"

"""sklearn-gmoe: the Guided Mixture of Experts of Darvish, Ivaldi and Pucci (Humanoids 2022).

Forecast, from wearable-sensor frames, what a person will do next (actions) and how they will
move and push on the ground (joint motion and shoe wrenches) over the next second, with
scikit-learn estimators.
"""

__all__ = ["GMoERegressorClassifier", "LSTMRegressorClassifier", "PAPER_GMOE", "save", "load",
           "AcceleratedGMoERegressorClassifier"]
__version__ = "0.1.0"


def __getattr__(name):
    # The estimators pull in torch and skorch (seconds to import): load them on first use, so
    # that `gmoe --help` and the datasets answer at once.
    if name in ("save", "load"):
        from . import persistence

        return getattr(persistence, name)
    if name == "AcceleratedGMoERegressorClassifier":  # data-parallel training (accelerate)
        from . import data_parallel

        return data_parallel.AcceleratedGMoERegressorClassifier
    if name in __all__:
        from . import estimator

        return getattr(estimator, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

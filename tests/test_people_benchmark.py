"""benchmarks/people.py: the frames every model is scored on, and that the references' choices
never see the test persons (on small made-up sessions; the loader on the real files if present)."""

import os
import sys

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "benchmarks"))
people = pytest.importorskip("people")


def made_up(person, session, n=300, seed=0):
    rng = np.random.default_rng(seed)
    X = pd.DataFrame(np.cumsum(rng.normal(size=(n, 6)), axis=0), columns=people.CHANNELS,
                     index=pd.Index(np.arange(n) / 25.0, name="time"))
    labels = np.repeat(["None", "WALKING", "SITTING"], [n // 3, n // 3, n - 2 * (n // 3)])
    return person, session, X, labels


def test_frames_have_the_longest_window_and_the_horizon_in_their_session():
    stack = people.Stack([made_up(1, 1, 100), made_up(1, 2, 80)])
    starts, ends = np.array([0, 100]), np.array([100, 180])
    which = np.searchsorted(starts, stack.frames, side="right") - 1
    assert (stack.frames - starts[which] >= people.LONGEST - 1).all()
    assert (stack.frames + people.HORIZON < ends[which]).all()
    assert len(stack.frames) == (100 - 14 - 25) + (80 - 14 - 25)


def test_held_out_are_the_last_training_persons_or_the_last_session():
    stack = people.Stack([made_up(p, s) for p in (1, 2, 3, 4, 5, 6) for s in (1, 2)])
    frames, held, note = people.held_out(stack)
    assert set(stack.persons[frames[held]]) == {6} and set(stack.persons[frames[~held]]) == {1, 2, 3, 4, 5}
    assert "person(s) 6" in note
    alone = people.Stack([made_up(7, 1), made_up(7, 2)])
    frames, held, note = people.held_out(alone)
    assert set(alone.sessions[frames[held]]) == {2} and "session(s) 2" in note


@pytest.mark.parametrize("row", ["ridge_row", "knn_row"])
def test_the_choices_do_not_depend_on_the_test_persons(row):
    train = people.Stack([made_up(p, s, seed=10 * p + s) for p in (1, 2, 3) for s in (1, 2)])
    notes = []
    for seed in (100, 200):  # two different sets of test persons
        test_stack = people.Stack([made_up(8, 1, seed=seed), made_up(9, 1, seed=seed + 1)],
                                  scaler=train.scaler, classes=train.classes)
        test = test_stack.samples(1)
        test["labelled"] = test_stack.labels[test_stack.frames + 1] != people.UNLABELLED
        scores, note = getattr(people, row)(train, test_stack, test)
        assert scores["mae"] is not None or scores["acc"] is not None
        notes.append(note)
    assert notes[0] == notes[1]


def test_loader_reads_a_real_session():
    path = os.path.join(people.DATA, "hapt_user01_exp01.txt.gz")
    if not os.path.exists(path):
        pytest.skip("HAPT data absent")
    (person, session, X, labels), *_ = people.load_sessions(people.DATA, persons=1)
    assert (person, session) == (1, 1) and list(X.columns) == people.CHANNELS
    assert X.index.name == "time" and len(X) == len(labels) and "None" in set(labels)


def test_change_precision_counts_the_predicted_changes_and_f1_the_true_ones():
    # three forecasts of two steps, all in action 0 at t
    test = {"current": np.array([0, 0, 0]), "actions": np.array([[0, 0], [1, 1], [0, 2]])}
    guess = np.array([[1, 0],   # step 1: a change predicted where none comes (wrong)
                      [1, 0],   # step 1: the change foreseen; step 2: missed
                      [0, 1]])  # step 2: a change predicted, to the wrong action
    precision, f1 = people.change_precision(test, guess)
    # step 1: 2 predicted changes, 1 right (1/2); step 2: 1 predicted, wrong (0)
    assert precision == pytest.approx((0.5 + 0.0) / 2)
    # step 1: recall 1/1, precision 1/2 -> F1 2/3; step 2: recall 0/2, precision 0 -> 0
    assert f1 == pytest.approx((2 / 3 + 0.0) / 2)
    precision, f1 = people.change_precision(test, np.zeros((3, 2), dtype=int))  # "continues"
    assert precision is None and f1 == 0.0


def test_a_window_longer_than_the_history_is_padded_with_the_sessions_first_frame():
    stack = people.Stack([made_up(1, 1, 100), made_up(1, 2, 80)])
    first = stack.frames[stack.frames >= 100][0]  # the second session's first usable frame
    assert first == 100 + people.LONGEST - 1
    windows = stack.samples(people.LONGEST + 5, np.array([first]))["windows"][0]
    assert np.array_equal(windows[:6], np.repeat(stack.Z[100][None], 6, axis=0))  # not session 1's
    assert np.array_equal(windows[5:], stack.Z[100 : first + 1])

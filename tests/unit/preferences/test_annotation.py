"""The book of people's answers: replay, undo, who sees which pair next, progress."""
from __future__ import annotations

import pytest

from splc_domain.preferences.annotation import AnnotationBook

pytestmark = pytest.mark.unit


def label(who: str, pair: int, choice: str = "left") -> dict:
    return {"kind": "label", "annotator": who, "pair": pair, "choice": choice}


def test_one_label_per_pair_spreads_two_annotators_over_different_pairs() -> None:
    book = AnnotationBook(pairs=4, per_pair=1)
    looking = {"ann": book.next_pair("ann")}
    assert looking["ann"] == 0
    assert book.next_pair("bob", looking) == 1          # ann is looking at 0: it is taken
    book.apply(label("ann", 0))
    assert book.next_pair("bob", {}) == 1 and book.next_pair("ann", {}) == 1
    for p in (1, 2, 3):
        book.apply(label("bob" if p % 2 else "ann", p, "right"))
    assert book.next_pair("ann") is None and book.next_pair("cid") is None
    assert book.progress() == {"labels": 4, "wanted": 4, "complete_pairs": 4, "pairs": 4}


def test_two_labels_per_pair_show_both_annotators_the_same_pairs() -> None:
    book = AnnotationBook(pairs=3, per_pair=2)
    assert book.next_pair("ann") == 0 and book.next_pair("bob", {"ann": 0}) == 0
    book.apply(label("ann", 0))
    assert book.next_pair("ann") == 1 and book.next_pair("bob") == 0
    book.apply(label("bob", 0, "equal"))
    assert book.label_counts() == [2, 0, 0] and book.next_pair("cid") == 1


def test_undo_takes_back_the_last_answer_and_skips_are_not_labels() -> None:
    book = AnnotationBook(pairs=5)
    book.apply(label("ann", 0))
    book.apply({"kind": "skip", "annotator": "ann", "pair": 1})
    assert [a.pair for a in book.labels()] == [0]
    assert book.progress("ann") == {"labels": 1, "wanted": 5, "complete_pairs": 1, "pairs": 5, "mine": 1, "my_skips": 1}
    assert book.next_pair("ann") == 2 and book.next_pair("bob") == 1   # ann's skip leaves pair 1 to others
    book.apply({"kind": "undo", "annotator": "ann"})                    # the skip is taken back
    assert book.next_pair("ann") == 1
    book.apply({"kind": "undo", "annotator": "ann"})
    assert book.labels() == [] and book.next_pair("ann") == 0
    with pytest.raises(ValueError, match="nothing to take back"):
        book.apply({"kind": "undo", "annotator": "ann"})


def test_replay_gives_the_same_book_as_the_answers_given_one_by_one() -> None:
    events = [label("ann", 0), label("bob", 1, "right"), {"kind": "undo", "annotator": "ann"}, label("ann", 2, "equal")]
    live = AnnotationBook(3)
    for e in events:
        live.apply(e)
    replayed = AnnotationBook.replay(3, 1, events)
    assert [(a.annotator, a.pair, a.choice) for a in replayed.labels()] == [("bob", 1, "right"), ("ann", 2, "equal")]
    assert replayed.labels() == live.labels()


@pytest.mark.parametrize("event, message", [
    ({"kind": "vote", "annotator": "a", "pair": 0}, "kind"),
    ({"kind": "label", "annotator": "", "pair": 0, "choice": "left"}, "annotator"),
    ({"kind": "label", "annotator": "a" * 65, "pair": 0, "choice": "left"}, "annotator"),
    ({"kind": "label", "annotator": "a\nb", "pair": 0, "choice": "left"}, "annotator"),
    ({"kind": "label", "annotator": "a", "pair": 3, "choice": "left"}, "pair"),
    ({"kind": "label", "annotator": "a", "pair": True, "choice": "left"}, "pair"),
    ({"kind": "label", "annotator": "a", "pair": 0, "choice": "up"}, "choice"),
])
def test_bad_events_are_refused_naming_the_field(event: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        AnnotationBook(3).apply(event)


def test_a_pair_is_answered_once_per_annotator() -> None:
    book = AnnotationBook(3, per_pair=2)
    book.apply(label("ann", 0))
    with pytest.raises(ValueError, match="already answered"):
        book.apply(label("ann", 0, "right"))
    book.apply(label("bob", 0, "right"))

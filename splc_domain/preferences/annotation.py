"""People labelling segment pairs: the book of their answers, replayed from an event log.

A labelling session shows a fixed list of pairs (sampled exactly as the labeller samples
them, so SPLC's and people's labels exist for the same pairs) to several annotators at
once. Everything an annotator does is an event, in order:

    {"kind": "label", "annotator": NAME, "pair": I, "choice": "left" | "right" | "equal"}
    {"kind": "skip",  "annotator": NAME, "pair": I}
    {"kind": "undo",  "annotator": NAME}

The event log is the session's only truth (it is appended as each answer is given);
:class:`AnnotationBook` replays it into who labelled what, and answers which pair an
annotator sees next. ``undo`` takes back that annotator's last label or skip, so the pair
is shown to them again. Each pair is wanted ``per_pair`` times (by different people); a
pair someone is looking at right now counts toward that, so two people starting together
are not both given the same pair when one label is wanted.

An event that cannot be applied (unknown kind, pair or choice, a bad annotator name, a pair
answered twice) raises ValueError naming the field; the book is then unchanged.

Choices follow Uni-RLHF's label values, the ones ``splc label --method human`` reads:
left (segment 0 better) 0, right (segment 1 better) 1, equal -1.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

CHOICE_LABELS: dict[str, int] = {"left": 0, "right": 1, "equal": -1}
"""An answer -> its label value (0: segment 0 preferred, 1: segment 1, -1: equally good)."""
EVENT_KINDS = ("label", "skip", "undo")
MAX_ANNOTATOR_NAME = 64


def check_annotator(name: object) -> str:
    """The annotator's name, stripped; one line of 1-64 printable characters."""
    if not isinstance(name, str) or not name.strip():
        raise ValueError("annotator: give a name")
    name = name.strip()
    if len(name) > MAX_ANNOTATOR_NAME or not name.isprintable():
        raise ValueError(f"annotator: at most {MAX_ANNOTATOR_NAME} printable characters")
    return name


@dataclass(frozen=True)
class Answer:
    """One annotator's standing answer on one pair: a choice, or None for a skip."""

    annotator: str
    pair: int
    choice: str | None
    order: int  # the event's position in the log (later answers have larger orders)


@dataclass
class AnnotationBook:
    """The standing answers of every annotator on ``pairs`` pairs, each pair wanted ``per_pair`` times."""

    pairs: int
    per_pair: int = 1
    _answers: dict[str, list[Answer]] = field(default_factory=dict)  # annotator -> answers in the order given
    _events: int = 0

    def __post_init__(self) -> None:
        if self.pairs < 1:
            raise ValueError(f"pairs: at least 1, got {self.pairs}")
        if self.per_pair < 1:
            raise ValueError(f"per_pair: at least 1, got {self.per_pair}")

    @classmethod
    def replay(cls, pairs: int, per_pair: int, events: Iterable[Mapping[str, Any]]) -> "AnnotationBook":
        book = cls(pairs, per_pair)
        for event in events:
            book.apply(event)
        return book

    def check(self, event: Mapping[str, Any]) -> dict[str, Any]:
        """The event in its canonical form (what the log keeps), or ValueError saying what is wrong."""
        kind = event.get("kind")
        if kind not in EVENT_KINDS:
            raise ValueError(f"kind: one of {EVENT_KINDS}, got {kind!r}")
        out: dict[str, Any] = {"kind": kind, "annotator": check_annotator(event.get("annotator"))}
        if kind == "undo":
            if not self._answers.get(out["annotator"]):
                raise ValueError("undo: nothing to take back")
            return out
        pair = event.get("pair")
        if isinstance(pair, bool) or not isinstance(pair, int) or not 0 <= pair < self.pairs:
            raise ValueError(f"pair: an index in [0, {self.pairs}), got {pair!r}")
        out["pair"] = pair
        if any(a.pair == pair for a in self._answers.get(out["annotator"], ())):
            raise ValueError(f"pair {pair}: already answered by {out['annotator']} (undo first)")
        if kind == "label":
            if event.get("choice") not in CHOICE_LABELS:
                raise ValueError(f"choice: one of {tuple(CHOICE_LABELS)}, got {event.get('choice')!r}")
            out["choice"] = event["choice"]
        return out

    def apply(self, event: Mapping[str, Any]) -> dict[str, Any]:
        """Applies one event (checked first) and returns its canonical form."""
        e = self.check(event)
        mine = self._answers.setdefault(e["annotator"], [])
        if e["kind"] == "undo":
            mine.pop()
        else:
            mine.append(Answer(e["annotator"], e["pair"], e.get("choice"), self._events))
        self._events += 1
        return e

    # ------------------------------------------------------------------ queries

    def annotators(self) -> list[str]:
        return sorted(self._answers)

    def labels(self) -> list[Answer]:
        """Every standing label (skips left out), in the order given."""
        return sorted((a for answers in self._answers.values() for a in answers if a.choice is not None),
                      key=lambda a: a.order)

    def label_counts(self) -> list[int]:
        counts = [0] * self.pairs
        for a in self.labels():
            counts[a.pair] += 1
        return counts

    def answered_by(self, annotator: str) -> set[int]:
        return {a.pair for a in self._answers.get(annotator, ())}

    def last_answer(self, annotator: str) -> Answer | None:
        mine = self._answers.get(annotator)
        return mine[-1] if mine else None

    def next_pair(self, annotator: str, looking: Mapping[str, int] | None = None) -> int | None:
        """The first pair ``annotator`` has not answered that still wants labels, counting the pairs that the
        other annotators in ``looking`` (annotator -> pair on their screen) are looking at; None when done."""
        counts = self.label_counts()
        for other, pair in (looking or {}).items():
            if other != annotator and 0 <= pair < self.pairs and pair not in self.answered_by(other):
                counts[pair] += 1
        mine = self.answered_by(annotator)
        for pair in range(self.pairs):
            if pair not in mine and counts[pair] < self.per_pair:
                return pair
        return None

    def progress(self, annotator: str | None = None) -> dict[str, int]:
        """Labels given and wanted in all; with ``annotator`` also theirs (labels and skips)."""
        counts = self.label_counts()
        out = {"labels": sum(counts), "wanted": self.pairs * self.per_pair,
               "complete_pairs": sum(c >= self.per_pair for c in counts), "pairs": self.pairs}
        if annotator is not None:
            mine = self._answers.get(annotator, [])
            out["mine"] = sum(a.choice is not None for a in mine)
            out["my_skips"] = sum(a.choice is None for a in mine)
        return out

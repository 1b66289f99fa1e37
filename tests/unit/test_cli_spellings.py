"""One word, one meaning: PROFILE names deploy profiles (``splc up``); sizes are ``--size`` and worlds ``--world``.
The old ``--profile`` of those commands still works for one release and says it is deprecated."""
from __future__ import annotations

import pytest

from services.cli.main import build_parser

pytestmark = pytest.mark.unit

RENAMED = [  # command words, the new option's dest and flag, a value other than its default
    (["pipeline"], "size", "--size", "paper"),
    (["collect"], "world", "--world", "paper"),
    (["evaluate", "policy.pt"], "world", "--world", "paper"),
]


@pytest.mark.parametrize("words, dest, new, value", RENAMED, ids=[w[0] for w, *_ in RENAMED])
def test_the_old_profile_flag_sets_the_new_option_and_says_so(words: list[str], dest: str, new: str, value: str,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert getattr(build_parser().parse_args([*words, "--profile", value]), dest) == value
    assert capsys.readouterr().err == f"splc {words[0]}: --profile is deprecated, use {new}\n"
    assert getattr(build_parser().parse_args([*words, new, value]), dest) == value
    default = getattr(build_parser().parse_args(words), dest)
    assert default != value and capsys.readouterr().err == ""  # the old spelling leaves the default alone
    with pytest.raises(SystemExit):
        build_parser().parse_args([*words, "--profile", "bogus"])  # same choices as the new option


@pytest.mark.parametrize("words", [w for w, *_ in RENAMED], ids=[w[0] for w, *_ in RENAMED])
def test_help_shows_only_the_new_spelling(words: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args([words[0], "--help"])
    assert "--profile" not in capsys.readouterr().out


def test_profile_still_names_the_deploy_profile_of_splc_up() -> None:
    assert build_parser().parse_args(["up", "local"]).profile == "local"

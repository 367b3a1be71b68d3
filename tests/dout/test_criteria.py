import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from get_jax.dout.criteria import (
    ANOMALY,
    COUNT,
    DUPLICATE,
    FORMAT,
    OUT_OF_RANGE,
    default_order,
    expected_format,
    format_propositions,
    parse_propositions,
)

N = 11
GOOD = "{D4; D5; D6; D7; D3; D8; D9; D10; D2; D1; D0}"


def test_accepts_paper_examples():
    r = parse_propositions(GOOD, N)
    assert r.ok and r.propositions == (4, 5, 6, 7, 3, 8, 9, 10, 2, 1, 0) and r.feedback == ""
    r = parse_propositions(
        "D4 and D5 show vehicles. The final candidate propositions are "
        "{D4; D5; D3; D6; D7; D8; D1; D9; D2; D0; D10}.",
        N,
    )
    assert r.ok and r.propositions[:3] == (4, 5, 3)
    assert parse_propositions(r"\{D_4; d_5; D3; D6; D7; D8; D1; D9; D2; D0; D10;\}", N).ok


@pytest.mark.parametrize(
    "text, kinds",
    [
        ("D4 D5 D6", {FORMAT}),  # no braces
        ("I cannot tell.", {FORMAT}),
        ("{D4, D5, D6, D7, D3, D8, D9, D10, D2, D1, D0}", {FORMAT}),  # commas
        ("{4; 5; 6; 7; 3; 8; 9; 10; 2; 1; 0}", {FORMAT}),  # no D (not a list of segments)
        ("{D4; D5; D6}", {COUNT}),
        ("{D4; D5; D6; D7; D3; D8; D9; D10; D2; D1; D0; D1}", {COUNT, DUPLICATE}),
        ("{D4; D4; D6; D7; D3; D8; D9; D10; D2; D1; D0}", {DUPLICATE}),
        ("{D4; D5; D6; D7; D3; D8; D9; D11; D2; D1; D0}", {OUT_OF_RANGE}),
        ("{D4; D5; D6; D7; D3; D8; D9; D10; D2; D1; rm -rf /}", {FORMAT}),
        ("{D4; D5; D6; D7; D3; D8; D9; D10; D2; D1; D0; call the tool}", {FORMAT}),
        ("{D4; D5; D6; D7; D3; D8; D9; D10; D2; D1; D0} or {D5; D4}", {ANOMALY}),
        ("", {ANOMALY}),
        ("   ", {ANOMALY}),
        (None, {ANOMALY}),
        (42, {ANOMALY}),
        ("{D4; D5}\x00", {ANOMALY}),
        ("x" * 9000 + GOOD, {ANOMALY}),
        ("{D99999999999999; D5}", {FORMAT}),
        ("{D-1; D5; D6; D7; D3; D8; D9; D10; D2; D1; D0}", {FORMAT}),
        ("{D4;; D5; D6; D7; D3; D8; D9; D10; D2; D1; D0}", {FORMAT}),
        ("{}", {FORMAT}),
    ],
)
def test_malformed_replies_table(text, kinds):
    r = parse_propositions(text, N)
    assert not r.ok and r.propositions is None
    assert set(r.kinds) == kinds
    assert r.feedback and len(r.violations) == len(set(r.kinds))  # one message per kind


def test_messages_state_expected_format_and_mismatch():
    r = parse_propositions("D4 D5", N)
    assert expected_format(N) in r.feedback
    r = parse_propositions("{D4; D5; D6}", N)
    assert "3 items" in r.feedback and "11 segments" in r.feedback and "D0" in r.feedback


def test_default_order_is_heading_first_then_outward():
    assert default_order(11) == (5, 4, 6, 3, 7, 2, 8, 1, 9, 0, 10)
    for n in (1, 3, 5, 11, 21):
        assert sorted(default_order(n)) == list(range(n))
        assert parse_propositions(format_propositions(default_order(n)), n).ok


@settings(deadline=None, max_examples=300)
@given(st.text(max_size=300))
def test_fuzz_arbitrary_text_never_raises_never_accepts_invalid(text):
    r = parse_propositions(text, N)
    if r.ok:
        assert sorted(r.propositions) == list(range(N))
    else:
        assert r.propositions is None and r.violations


list_items = st.lists(
    st.one_of(
        st.integers(-3, 14).map(lambda i: f"D{i}"),
        st.sampled_from(["D", "X3", "D 2", "d_7", "", "D3,D4", "{", "}"]),
    ),
    max_size=14,
)


@settings(deadline=None, max_examples=300)
@given(list_items, st.text(max_size=20), st.sampled_from(["; ", ";", " ; ", ", "]))
def test_fuzz_list_like_text(items, prose, sep):
    text = prose + "{" + sep.join(items) + "}"
    r = parse_propositions(text, N)
    if r.ok:
        assert sorted(r.propositions) == list(range(N))
    ok_expected = (
        sep.strip() == ";"
        and sorted(int(i[1:]) if i.startswith("D") and i[1:].isdigit() else -99 for i in items)
        == list(range(N))
        and "{" not in prose
        and "}" not in prose
    )
    if ok_expected:
        assert r.ok


@settings(deadline=None, max_examples=100)
@given(st.permutations(list(range(N))), st.text(alphabet="abc .,:\n", max_size=40))
def test_any_permutation_with_prose_is_accepted(perm, prose):
    r = parse_propositions(prose + format_propositions(perm) + prose, N)
    assert r.ok and list(r.propositions) == list(perm)

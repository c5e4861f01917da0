"""The README's generated blocks and the page "How this book was made" are what the code generates."""

from trex_core import generated


def test_readme_and_provenance_are_up_to_date():
    assert generated.main(["--check"]) == 0, "run `python -m trex_core.generated`"


def test_a_typed_number_in_a_block_is_stale():
    text = generated.README.read_text()
    start = text.index("<!-- BEGIN generated:experts -->\n") + len("<!-- BEGIN generated:experts -->\n")
    tampered = text[:start] + "| MO-Ant | 0.5;0.5 | 9999 |\n" + text[start:]
    assert generated.render_readme(tampered) == text


def test_the_bar_is_read_from_the_cards():
    cards = generated._cards()
    block = generated.experts_block(cards)
    for card in cards.values():
        assert f"{card['hypervolume']['expert']:.4g}" in block

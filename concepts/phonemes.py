"""Phoneme inventories: the alphabet that word segmentation and word voting work on.

The robot has no lexicon, only a phoneme recogniser. What it hears is a string
over a small romanised inventory, one character per phoneme (the word paper's
recogniser outputs Japanese phonemes; ours are romanised the same way). The
inventory also carries which phonemes sound alike, which a recognition-error
channel uses for its substitutions.

Everything that learns from phoneme strings (:class:`~graspling.concepts.npylm.NPYLM`,
:class:`~graspling.concepts.word_voting.Lexicon`) remembers its inventory and
refuses strings, or saved models, of another one.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from graspling.errors import InvalidInput


class PhonemeError(InvalidInput):
    """A phoneme string that cannot be used: empty, or with characters outside the inventory."""


class UnknownPhoneme(PhonemeError):
    """A character that is not a phoneme of the inventory."""


class EmptyUtterance(PhonemeError):
    """An utterance (or word) with no phonemes."""


class InventoryMismatch(InvalidInput):
    """A model or lexicon made over another phoneme inventory than the one in use."""


#: Vowels and consonants of the default inventory (Japanese-like romanisation).
VOWELS = "aeiou"
CONSONANTS = "kgsztdnhbpmrwyfj"

#: Groups of phonemes a recogniser confuses with each other (substitutions stay
#: mostly inside a group): vowel neighbours, voiced/unvoiced pairs, nasals,
#: liquids and glides.
DEFAULT_SIMILAR: tuple[str, ...] = ("ao", "ou", "ei", "iu", "kg", "sz", "td", "pb", "fh",
                                    "mn", "rw", "yj", "zj")


@dataclass(frozen=True)
class PhonemeInventory:
    """A set of single-character phonemes, and which of them sound alike.

    Parameters
    ----------
    phonemes : str
        The phonemes, one character each, no repeats.
    similar : tuple of str
        Groups of mutually confusable phonemes (each a string of phonemes).

    Examples
    --------
    >>> inv = PhonemeInventory.default()
    >>> inv.encode("kappu").tolist()[:2], inv.size
    ([5, 0], 21)
    >>> inv.check("koppu")
    'koppu'
    """

    phonemes: str = VOWELS + CONSONANTS
    similar: tuple[str, ...] = DEFAULT_SIMILAR
    _index: Mapping[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.phonemes, str) or not self.phonemes:
            raise InvalidInput("a phoneme inventory needs at least one phoneme (a non-empty str)")
        if len(set(self.phonemes)) != len(self.phonemes):
            raise InvalidInput(f"phoneme inventory {self.phonemes!r} repeats a phoneme")
        if any(c.isspace() for c in self.phonemes):
            raise InvalidInput("whitespace cannot be a phoneme")
        for group in self.similar:
            outside = sorted(set(group) - set(self.phonemes))
            if outside:
                raise InvalidInput(f"similar-phoneme group {group!r} has phonemes outside the "
                                   f"inventory: {outside}")
        object.__setattr__(self, "_index", {c: i for i, c in enumerate(self.phonemes)})

    @classmethod
    def default(cls) -> "PhonemeInventory":
        """The 21-phoneme romanised inventory (5 vowels, 16 consonants)."""
        return cls()

    @property
    def size(self) -> int:
        return len(self.phonemes)

    def neighbours(self, phoneme: str) -> str:
        """The phonemes that sound like ``phoneme`` (its similar groups, itself excluded)."""
        out = []
        for group in self.similar:
            if phoneme in group:
                out.extend(c for c in group if c != phoneme and c not in out)
        return "".join(out)

    def check(self, text: str, *, what: str = "utterance") -> str:
        """Return ``text`` if it is a non-empty string of phonemes of this inventory.

        Raises
        ------
        EmptyUtterance, UnknownPhoneme, PhonemeError
        """
        if not isinstance(text, str):
            raise PhonemeError(f"a {what} must be a str of phonemes, got {type(text).__name__}")
        if not text:
            raise EmptyUtterance(f"empty {what}: there are no phonemes to segment")
        bad = sorted(set(text) - self._index.keys())
        if bad:
            raise UnknownPhoneme(f"{what} {text[:40]!r} has characters outside the phoneme "
                                 f"inventory {self.phonemes!r}: {bad}")
        return text

    def check_all(self, texts: Iterable[str], *, what: str = "utterance") -> list[str]:
        """:meth:`check` every string; also refuses an empty collection."""
        if isinstance(texts, str):
            raise PhonemeError(f"expected a sequence of {what}s, got one str; wrap it in a list")
        out = [self.check(t, what=what) for t in texts]
        if not out:
            raise EmptyUtterance(f"no {what}s given")
        return out

    def encode(self, text: str) -> np.ndarray:
        """Phoneme indices of a checked string, as int32."""
        index = self._index
        return np.fromiter((index[c] for c in self.check(text)), dtype=np.int32, count=len(text))

    def decode(self, codes: Iterable[int]) -> str:
        return "".join(self.phonemes[int(i)] for i in codes)

    def same_as(self, phonemes: str, *, what: str = "model") -> None:
        """Raise :class:`InventoryMismatch` unless ``phonemes`` is this inventory's alphabet."""
        if phonemes != self.phonemes:
            raise InventoryMismatch(f"the {what} was made over the phoneme inventory {phonemes!r}, "
                                    f"not {self.phonemes!r}")

    # -- romanisation ------------------------------------------------------
    def romanise(self, word: str) -> str:
        """A written (English) word in this inventory: letters mapped, doubled phonemes merged.

        The default inventory has no l, v, c, q, x: they become r, b, k, k, ks,
        as a Japanese ear would write them (th, sh, ch become z, s, t); letters
        with no mapping are dropped, and a consonant without a vowel after it
        gets one (u, or o after t and d).

        Examples
        --------
        >>> PhonemeInventory.default().romanise("plastic bottle")
        'purasutiku botore'
        """
        words = [self._romanise_word(w) for w in word.lower().split()]
        return " ".join(w for w in words if w)

    def _romanise_word(self, word: str) -> str:
        for digraph, ph in _DIGRAPHS:
            word = word.replace(digraph, ph)
        mapped = []
        for letter in word:
            for ph in _LETTERS.get(letter, letter):
                if ph in self._index:
                    mapped.append(ph)
        # Japanese-like syllables: a consonant not followed by a vowel gets one
        # (u, or o after t/d), so that words read as the recogniser would hear them.
        mapped = [ph for i, ph in enumerate(mapped) if i == 0 or mapped[i - 1] != ph]
        vowels = set(VOWELS) & set(self._index)
        out: list[str] = []
        for i, ph in enumerate(mapped):
            out.append(ph)
            nxt = mapped[i + 1] if i + 1 < len(mapped) else None
            if vowels and ph not in vowels and ph != "n" and (nxt is None or nxt not in vowels):
                filler = "o" if ph in "td" else "u"
                if filler in self._index:
                    out.append(filler)
        return "".join(out)


_DIGRAPHS = (("th", "z"), ("sh", "s"), ("ch", "t"), ("ck", "k"), ("ee", "i"), ("oo", "u"))
_LETTERS = {"l": "r", "v": "b", "c": "k", "q": "k", "x": "ks"}

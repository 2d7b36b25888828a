"""Whether a model file is the one its card names (``verify_weights``), checked at every load.

* a ``card.json`` beside the file (the shipped weights' card, ``scripts/ship_weights.py``): its
  ``networks.<kind>.file`` / ``sha256`` entries; the file's sha256 must be the one listed for its name,
  and a file the card does not list is refused too;
* no card (a lab's own ``grip train`` output, which writes none): the ``content_sha256`` that
  ``save_model`` puts in the model header (header and tensors) must match the content. This catches
  corruption (flipped bytes, truncation), not a deliberate edit that recomputes the digest;
* neither (a model file written before ``content_sha256`` existed): refused.

A refused file raises ``WeightsVerificationError`` (one line: the file, the expected and the actual
hash), unless ``allow_unverified`` (``--allow-unverified-weights``): then it is used, and the
provenance of what the pipeline writes says ``weights_verified: false``. Inference
(``Pipeline.from_files`` / ``for_stage``), evaluation and training (a CNet that RNet trains on) all load
through it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from grip.files import sha256_file
from grip.models.checkpoint import stored_content_digest

CARD_FILE = "card.json"  # beside shipped weights: networks.<kind>.{file, sha256}
ALLOW_FLAG = "--allow-unverified-weights"


class WeightsVerificationError(ValueError):
    """A model file is not the one its card (or its own header digest) names; one line: file, expected, actual."""


@dataclass(frozen=True)
class WeightsCheck:
    """What ``verify_weights`` found for one model file.

    Attributes:
        path: the model file; sha256: its bytes' sha256 (what provenance records).
        verified_by: ``"card"`` (listed with this sha256 in ``card.json`` beside it), ``"header"`` (its
            ``content_sha256`` matches its content), or ``""``: unverified (allowed by the caller).
        problem: why it is unverified (one line), else ``""``.
    """

    path: Path
    sha256: str
    verified_by: str
    problem: str = ""

    @property
    def verified(self) -> bool:
        return bool(self.verified_by)


def card_hashes(card: Path) -> dict[str, str]:
    """file name -> sha256 of the networks a weights card lists; ``WeightsVerificationError`` if unreadable."""
    try:
        networks = json.loads(card.read_text(encoding="utf-8"))["networks"]
        hashes = {str(entry["file"]): str(entry["sha256"]).lower() for entry in networks.values()}
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise WeightsVerificationError(
            f"{card}: is not a readable weights card (networks.<kind>.file and sha256): {type(exc).__name__}: {exc}"
        ) from exc
    return hashes


def verify_weights(path: str | Path, allow_unverified: bool = False) -> WeightsCheck:
    """Check a model file against its card or its header digest (module docstring); ``WeightsVerificationError``
    naming the file, the expected and the actual hash unless ``allow_unverified``."""
    path = Path(path)
    actual = sha256_file(path)
    card = path.parent / CARD_FILE
    if card.is_file():
        expected = card_hashes(card).get(path.name)
        if expected == actual:
            return WeightsCheck(path, actual, "card")
        if expected is None:
            problem = f"{path}: not listed in {card} (expected: an entry with its sha256; actual sha256 {actual})"
        else:
            problem = f"{path}: sha256 does not match {card}: expected {expected}, actual {actual}"
    else:
        stored, content = stored_content_digest(path)
        if stored == content:
            return WeightsCheck(path, actual, "header")
        if stored is None:
            problem = (
                f"{path}: no {CARD_FILE} beside it and no content_sha256 in its header, nothing to verify it "
                f"against (expected: a listed sha256; actual sha256 {actual})"
            )
        else:
            problem = f"{path}: content does not match its header's content_sha256: expected {stored}, actual {content}"
    if not allow_unverified:
        raise WeightsVerificationError(f"{problem}; pass {ALLOW_FLAG} to use it anyway")
    return WeightsCheck(path, actual, "", problem)

"""The shipped default weights: they load for Anny, the model card describes exactly these files, 30 MB in all."""

from __future__ import annotations

import hashlib
import json

import pytest

from grip.inference import DEFAULT_WEIGHTS, WEIGHTS_DIR
from grip.inference.weights import sensor_config_of
from grip.models import load_model

BUDGET_BYTES = 30 * 2**20


@pytest.mark.parametrize("kind", ["cnet", "rnet", "anet"])
def test_each_shipped_network_loads_for_anny(anny, kind):
    path = DEFAULT_WEIGHTS[kind]
    model = load_model(path, anny, sensor_config_of(path), kind)
    assert not model.training
    assert all(p.dtype.is_floating_point for p in model.parameters())


def test_the_model_card_names_these_files_and_they_fit_the_budget():
    card = json.loads((WEIGHTS_DIR / "card.json").read_text())
    assert set(card["networks"]) == {"cnet", "rnet", "anet"}
    for kind, entry in card["networks"].items():
        data = DEFAULT_WEIGHTS[kind].read_bytes()
        assert entry["bytes"] == len(data) and entry["sha256"] == hashlib.sha256(data).hexdigest(), kind
        assert (WEIGHTS_DIR / f"{kind}_curves.png").is_file()
    assert sum(entry["bytes"] for entry in card["networks"].values()) <= BUDGET_BYTES
    assert "## Test split" in (WEIGHTS_DIR / "MODEL_CARD.md").read_text()

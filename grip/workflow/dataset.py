"""The workflow's view of a dataset: its sequence table, and canonical files prepared for the pipeline.

``sequence_table(config)`` lists a dataset's sequences when Snakemake parses the workflow, without
reading any motion: for ``source.adapter: synth`` from the synth config's plan, for ``canonical``
(a folder of canonical ``.h5`` files) from each file's attributes, and for the dataset adapters
(GRAB, InterCap, generic, ...) from the adapter's file-name listing. Every id is checked
(``check_sequence_id``), so an id from a config can never lead outside the results folder.

For synth the plan is what ``grip synth`` tries; a sequence none of whose grasps pass the gates is
not written. The workflow's synth rule is a checkpoint: what runs after it is the sequences synth
really wrote (``written_synth_entries``), and ``synth_failures`` names the planned ones it did not.

``prepare_input`` is the pipeline's ingestion of a canonical file: the input hands set to what the
config asks (flat by default: the hands the dataset is upgraded from), the object mesh pointed at
the workflow's cleaned mesh, validated, written atomically.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from grip.body import load_body_model
from grip.data.adapters import get_adapter
from grip.data.adapters.base import check_sequence_id
from grip.data.input_hands import with_input_hands
from grip.data.sequence import SequenceFormatError, read_sequence, write_sequence
from grip.data.untrusted_hdf5 import open_untrusted
from grip.files import is_failure_marker, portable_path, sha256_file
from grip.models.checkpoint import ModelFileError, read_header
from grip.paths import DEFAULT_WEIGHTS
from grip.synth.config import load_config, plan
from grip.workflow.batch import last_error

NETWORKS = ("cnet", "rnet", "anet")
ADAPTERS = ("synth", "canonical", "generic", "grab", "intercap", "mogaze", "behave", "skeleton")


class DatasetConfigError(ValueError):
    """The dataset section of a workflow config cannot be resolved (the message says what is missing)."""


@dataclass(frozen=True)
class TableEntry:
    """One sequence: ``source`` is the file ingestion reads; ``object_id`` keys its cleaned mesh."""

    sequence_id: str
    object_id: str
    source: str
    split: str | None = None


def sequence_table(config: dict[str, Any], results: str = "results") -> dict[str, TableEntry]:
    """sequence id -> entry, in a stable order; ``source.only`` restricts it."""
    source = config.get("source", {})
    adapter = source.get("adapter", "synth")
    if adapter == "synth":
        entries = _synth_entries(source, f"{results}/{config['dataset']}/synth")
    elif adapter == "canonical":
        entries = _canonical_entries(_root(source))
    else:
        entries = _adapter_entries(adapter, source, config)
    only = source.get("only") or []
    if only:
        missing = sorted(set(only) - {e.sequence_id for e in entries})
        if missing:
            raise DatasetConfigError(f"source.only names sequences the dataset does not have: {missing}")
        entries = [e for e in entries if e.sequence_id in set(only)]
    for entry in entries:
        check_sequence_id(entry.sequence_id)
        check_sequence_id(entry.object_id)
    return {e.sequence_id: e for e in entries}


WHERE_TO_GET = {
    "grab": "GRAB from https://grab.is.tue.mpg.de (registration; unpack grab/s1..s10 and tools/object_meshes)",
    "intercap": "InterCap from https://intercap.is.tue.mpg.de (registration; the Res/<subject>/<object>/Seg_* folders)",
    "mogaze": "MoGaze from https://humans-to-robots-motion.github.io/mogaze (p<n>_<k>_human_data.hdf5, objects)",
    "behave": "BEHAVE from https://virtualhumans.mpi-inf.mpg.de/behave (the sequences with smpl_fit_all.npz)",
    "generic": "your files in the generic layout (docs/generic_format.md)",
    "skeleton": "your joint-position files in the generic layout (grip.data.adapters.skeleton)",
    "canonical": "canonical sequence files (docs/sequence_format.md)",
}


def _root(source: dict[str, Any]) -> Path:
    adapter = source.get("adapter", "synth")
    what = WHERE_TO_GET.get(adapter, "the dataset")
    root = source.get("root")
    if not root:
        raise DatasetConfigError(f"source.root is not set: give the folder that holds {what}")
    root = Path(root)
    if not root.is_dir():
        raise DatasetConfigError(f"source.root {root} does not exist: put {what} there, or fix source.root")
    return root


def _synth_entries(source: dict[str, Any], synth_dir: str) -> list[TableEntry]:
    if not source.get("config"):
        raise DatasetConfigError("source.config is not set: give the synth YAML (e.g. config/synth/demo.yaml)")
    jobs = plan(load_config(Path(source["config"])))
    return [
        TableEntry(j.sequence_id, j.object_id, f"{synth_dir}/sequences/{j.split}/{j.sequence_id}.h5", j.split)
        for j in jobs
    ]


def _synth_card(synth_dir: str | Path) -> dict[str, Any] | None:
    """``card.json`` of a ``grip synth`` output folder, or None when it has none (synth did not finish)."""
    card = Path(synth_dir) / "card.json"
    if not card.is_file():
        return None
    try:
        data = json.loads(card.read_text())
    except (OSError, ValueError) as exc:
        raise DatasetConfigError(f"{card}: cannot be read ({exc})") from exc
    if not isinstance(data, dict) or not isinstance(data.get("sequences_list", []), list):
        raise DatasetConfigError(f"{card}: not a grip synth dataset card")
    return data


def written_synth_entries(synth_dir: str | Path) -> list[TableEntry]:
    """The sequences ``grip synth`` really wrote into ``synth_dir``, in its card's order: the card's
    ``sequences_list`` entries with ``ok`` whose ``sequences/<split>/<id>.h5`` exists. Ids (and splits, a
    path part) are checked as in ``sequence_table``; no card (synth did not finish): none."""
    card = _synth_card(synth_dir)
    entries = []
    for result in card.get("sequences_list", []) if card else []:
        if not result.get("ok"):
            continue
        keys = ("sequence_id", "object_id", "split")
        sequence_id, object_id, split = (check_sequence_id(result.get(k)) for k in keys)
        source = f"{synth_dir}/sequences/{split}/{sequence_id}.h5"
        if Path(source).is_file():
            entries.append(TableEntry(sequence_id, object_id, source, split))
    return entries


def synth_failures(dataset: str, synth_dir: str | Path, planned: list[str], root: str | Path = ".") -> dict:
    """sequence id -> ``{"stage": "synth", "log", "error"}`` (as ``collect_failures``) for each ``planned`` id
    synth did not write: the card's error (``failed_sequences``), else the synth log's last error line."""
    root = Path(root)
    card = _synth_card(root / synth_dir) or {}
    written = {e.sequence_id for e in written_synth_entries(root / synth_dir)}
    log = root / "logs" / "synth" / f"{dataset}.log"
    errors = card.get("failed_sequences") or {}
    missing = [s for s in planned if s not in written]
    fallback = last_error(log) if missing and not card else "synth wrote no file for it"
    return {s: {"stage": "synth", "log": str(log), "error": str(errors.get(s) or fallback)} for s in missing}


def _canonical_entries(root: Path) -> list[TableEntry]:
    """Every ``.h5`` under ``root``; a file whose object cannot be read is listed under the object
    ``unreadable_<id>``, so its own jobs fail with the reader's error and the others go on."""
    entries = []
    for path in sorted(root.rglob("*.h5")):
        sequence_id = path.relative_to(root).with_suffix("").as_posix()
        try:
            with open_untrusted(path, SequenceFormatError) as f:
                object_id = str(f["object"].attrs["id"])
        except (OSError, KeyError, ValueError, TypeError, RuntimeError, SystemError):  # a damaged file fails alone
            object_id = "unreadable_" + sequence_id.replace("/", "_")
        entries.append(TableEntry(sequence_id, object_id, str(path)))
    return entries


def _adapter_entries(adapter: str, source: dict[str, Any], config: dict[str, Any]) -> list[TableEntry]:
    if adapter not in ADAPTERS:
        raise DatasetConfigError(f"source.adapter {adapter!r}: one of {ADAPTERS}")
    root = _root(source)
    listed = get_adapter(adapter, **_adapter_options(adapter, config)).list_sequences(root)
    return [TableEntry(e.id, e.object_id or e.id.replace("/", "_"), str(e.path), e.split) for e in listed]


def _adapter_options(adapter: str, config: dict[str, Any]) -> dict[str, Any]:
    """The adapter's constructor options: ``body_model.smplx_dir`` where it reads SMPL-X, plus ``source.options``."""
    body = config.get("body_model", {})
    options = {"smplx_dir": body.get("smplx_dir")} if adapter in ("grab", "intercap", "behave") else {}
    return options | dict(config.get("source", {}).get("options") or {})


def prepare_input(
    src: str | Path, out: str | Path, mesh: str | Path, input_hands: str = "flat", smplx_dir: str | None = None
) -> Path:
    """Write ``src`` (canonical) to ``out`` with ``input_hands`` fingers and ``mesh`` as its object mesh."""

    seq = read_sequence(src)
    if input_hands != "keep":
        body = load_body_model(seq.body_model, model_dir=smplx_dir, gender=seq.gender)
        seq = with_input_hands(seq, body, input_hands)
    mesh = Path(mesh)
    if not mesh.is_file():
        raise SequenceFormatError(mesh, "object/mesh", "the cleaned object mesh does not exist")
    seq.object_mesh = portable_path(mesh, Path(out).parent)
    seq.object_mesh_sha256 = sha256_file(mesh, chars=16)
    seq.provenance = seq.provenance | {
        "source_file": portable_path(src),
        "source_sha256": sha256_file(Path(src), chars=16),
    }
    return write_sequence(seq, out)


def raw_object_mesh(sequence_file: str | Path) -> Path:
    """The object mesh a canonical file names (relative paths are relative to the file's folder)."""
    seq = read_sequence(sequence_file)
    path = Path(seq.object_mesh)
    return path if path.is_absolute() else Path(sequence_file).parent / path


def read_split_file(path: str | Path, table: dict[str, TableEntry]) -> dict[str, str]:
    """sequence id -> split from a JSON/YAML mapping split -> [ids] (``train.split_file``).

    DatasetConfigError for an unreadable file, an id in two splits, or an id the table does not have.
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())  # JSON is YAML
    except (OSError, yaml.YAMLError) as exc:
        raise DatasetConfigError(f"train.split_file {path}: cannot be read ({exc})") from exc
    if not isinstance(data, dict) or not all(isinstance(v, list) for v in data.values()):
        raise DatasetConfigError(f"train.split_file {path}: must map split names to lists of sequence ids")
    splits: dict[str, str] = {}
    for split, ids in data.items():
        for sid in ids:
            if sid not in table:
                raise DatasetConfigError(f"train.split_file {path}: split {split!r}: {sid!r} is not in the dataset")
            if sid in splits:
                raise DatasetConfigError(f"train.split_file {path}: {sid!r} is in {splits[sid]!r} and {split!r}")
            splits[sid] = str(split)
    return splits


def retargets(config: dict[str, Any], cnet: str | Path) -> bool:
    """Whether the workflow retargets (``body_model.retarget``): on ``auto``, when the CNet file's body model
    (its header's ``spec.body_model``, e.g. "anny-..." or "smplx-neutral-...") is not the dataset's."""
    body = config.get("body_model", {})
    if body.get("retarget", "auto") == "off" or not Path(cnet).is_file():
        return False
    try:
        weights_model = str(read_header(cnet)["spec"]["body_model"]).split("-")[0]
    except (ModelFileError, KeyError, TypeError):  # not a grip model file: predict_hands names the problem
        return False
    return weights_model != body.get("name", "anny")


def weight_paths(weights: dict[str, str | None]) -> dict[str, str]:
    """Network name -> weights file: the config's, else the shipped default (``grip/models/weights/``)."""
    return {name: str(weights.get(name) or DEFAULT_WEIGHTS[name]) for name in NETWORKS}


def collect_failures(dataset: str, sequences: dict[str, str], stages: list[str], root: str | Path = ".") -> dict:
    """sequence id -> the first failed stage and the last error line of its log, for sequences lacking outputs.

    ``sequences`` maps sequence id -> object id. ``stages`` are ``"rule:pattern"`` strings in DAG
    order, patterns with ``{dataset}``, ``{sequence}`` and ``{object}`` (logs are
    ``logs/<rule>/<dataset>/<sequence or object>.log``); the first stage whose output is missing is
    the one that failed (or never ran because an earlier one failed).
    """
    root = Path(root)
    failures = {}
    for sequence, object_id in sequences.items():
        for stage in stages:
            rule, pattern = stage.split(":", 1)
            output = root / pattern.format(dataset=dataset, sequence=sequence, object=object_id)
            if output.exists() and not is_failure_marker(output):
                continue
            key = object_id if "{object}" in pattern else sequence
            log = root / "logs" / rule / dataset / f"{key}.log"
            failures[sequence] = {"stage": rule, "log": str(log), "error": last_error(log)}
            break
    return failures

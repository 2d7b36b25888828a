# Shared workflow pieces: config validation, the sequence table, wildcard constraints, input functions.
import grip
from functools import lru_cache
from grip.workflow.dataset import sequence_table
from grip.workflow.dataset import weight_paths
from types import SimpleNamespace
from snakemake.utils import validate

validate(config, "../schemas/config.schema.yaml")


def resolve_path(path):
    """A config path: as given if it exists (or is absolute), else relative to the workflow's folder."""
    from pathlib import Path

    if path is None or Path(path).is_absolute() or Path(path).exists():
        return path
    return str(Path(workflow.basedir) / path)


config["source"]["config"] = resolve_path(config["source"].get("config"))
config["source"]["root"] = resolve_path(config["source"].get("root"))
GRIP_VERSION = grip.__version__
DATASET = config["dataset"]
ADAPTER = config["source"]["adapter"]
SYNTH_DIR = f"results/{DATASET}/synth"
CONDA_ENV = "../../envs/grip.yaml"
# The parse-time table; for synth, its plan: what runs is table() (input functions only).
PLANNED = sequence_table(config)
WEIGHTS = weight_paths(config["weights"])
# The body-model options of every command that loads a body (params.body): the SMPL-X model folder when one is
# set. A sequence file names its own body model and gender; grip train is also told them (training_options).
BODY = config["body_model"]
BODY_OPTIONS = f"--smplx-dir {BODY['smplx_dir']}" if BODY.get("smplx_dir") else ""


wildcard_constraints:
    dataset=r"[A-Za-z0-9][A-Za-z0-9_.-]*",
    object=r"[A-Za-z0-9][A-Za-z0-9_.+-]*",
    sequence=r"[A-Za-z0-9][A-Za-z0-9_.+-]*(/[A-Za-z0-9][A-Za-z0-9_.+-]*)*",


def table():
    """sequence id -> TableEntry of the sequences the workflow runs, for input functions (and params): the
    parse-time table, or for synth the planned sequences synth really wrote (after its checkpoint).
    """
    if ADAPTER != "synth":
        return PLANNED
    return written_table(checkpoints.synth.get(dataset=DATASET).output[0])


def written_table(synth_dir):
    """The planned sequences found written in the synth folder (none before synth finished), in plan order."""
    from pathlib import Path

    card = Path(synth_dir) / "card.json"
    return _written_table(str(synth_dir), card.stat().st_mtime_ns if card.is_file() else None)


@lru_cache
def _written_table(synth_dir, card_mtime):
    from grip.workflow.dataset import written_synth_entries

    written = {e.sequence_id: e for e in written_synth_entries(synth_dir)}
    return {s: written[s] for s in PLANNED if s in written}


def table_entry(wildcards):
    """The table's entry of ``wildcards.sequence``; a clear error for a sequence it does not have."""
    entries = table()
    if wildcards.sequence not in entries:
        why = " (synth did not write it: see its card.json)" if wildcards.sequence in PLANNED else ""
        raise ValueError(f"sequence {wildcards.sequence!r} is not in dataset {DATASET!r}{why}")
    return entries[wildcards.sequence]


def objects():
    return sorted({entry.object_id for entry in table().values()})


def results(stage, pattern):
    """results/<dataset>/<stage>/<pattern> for every sequence (in input functions: table())."""
    return [f"results/{DATASET}/{stage}/{s}{pattern}" for s in table()]


def raw_sequence(wildcards):
    """The canonical file a sequence starts from: the synth output, a canonical file, or a converted one."""
    if ADAPTER == "synth":
        return f"results/{wildcards.dataset}/synth"
    if ADAPTER == "canonical":
        return table_entry(wildcards).source
    return f"results/{wildcards.dataset}/raw/{wildcards.sequence}.h5"


def raw_sequence_file(wildcards):
    """Like ``raw_sequence`` but the file itself (inside the synth folder for synth)."""
    if ADAPTER == "synth":
        return table_entry(wildcards).source
    return raw_sequence(wildcards)


def first_of_object(wildcards):
    """A sequence showing ``wildcards.object``: its raw file names the object's mesh."""
    found = [s for s, e in table().items() if e.object_id == wildcards.object]
    if not found:
        raise ValueError(f"object {wildcards.object!r}: no sequence of dataset {DATASET!r} shows it")
    return found[0]


def object_raw(wildcards):
    sequence = first_of_object(wildcards)
    return raw_sequence(SimpleNamespace(dataset=wildcards.dataset, sequence=sequence))


def object_raw_file(wildcards):
    sequence = first_of_object(wildcards)
    return raw_sequence_file(SimpleNamespace(dataset=wildcards.dataset, sequence=sequence))


def mesh_of(wildcards):
    """The cleaned mesh of a sequence's object."""
    return f"results/{wildcards.dataset}/meshes/{table_entry(wildcards).object_id}.ply"


def mesh_setting(name):
    """A cleaning parameter for one object: its override in meshes.objects, else the default."""
    return lambda wildcards: config["meshes"]["objects"].get(wildcards.object, {}).get(name, config["meshes"][name])


def hands_input(wildcards):
    """What the hand networks start from: the denoised arms if ANet runs, else the prepared input."""
    stage = "arms" if config["arms"]["denoise"] else "input"
    return f"results/{wildcards.dataset}/{stage}/{wildcards.sequence}.h5"


def final_outputs(wildcards):
    """The default target's input function: every sequence's outputs and the report."""
    return [
        *results("hands", ".h5"),
        *results("physics", ".json"),
        *results("metrics", ".json"),
        *results("previews", ".mp4"),
        *results("export", ".h5"),
        f"results/{DATASET}/report/summary.html",
    ]


# The per-sequence stages in DAG order: the first whose output (the rule's first) is missing is where a
# sequence failed (grip.workflow.dataset.collect_failures).
FAILURE_STAGES = (
    "clean_mesh",
    "ingest",
    "sensors",
    "predict_hands",
    "refine_hands",
    "check_physics",
    "compute_metrics",
)


def failure_stages():
    """``rule:output pattern`` of each of FAILURE_STAGES, from the rules' own outputs (once every rule is defined)."""
    return [f"{name}:{getattr(rules, name).output[0]}" for name in FAILURE_STAGES]


def write_failures():
    """results/<dataset>/report/failures.json: the sequences without outputs, their failed stage and error."""
    import json
    import os
    from grip.workflow.dataset import collect_failures

    path = f"results/{DATASET}/report/failures.json"
    os.makedirs(os.path.dirname(path), exist_ok=True)
    partial = f"{path}.tmp"
    failures = {}
    entries = PLANNED
    # no checkpoint here: read what the synth folder holds (nothing if synth failed)
    if ADAPTER == "synth":
        from grip.workflow.dataset import synth_failures

        entries = written_table(SYNTH_DIR)
        failures = synth_failures(DATASET, SYNTH_DIR, list(PLANNED))
    object_of = {s: e.object_id for s, e in entries.items()}
    with open(partial, "w") as handle:
        json.dump(
            failures | collect_failures(DATASET, object_of, failure_stages()),
            handle,
            indent=1,
        )
    os.replace(partial, path)
    return path


def synth_folder(wildcards):
    """For synth, its folder: the report lists its card's failed_sequences (planned, not written); else none."""
    return f"results/{wildcards.dataset}/synth" if ADAPTER == "synth" else []


# -- splits: training (train + validation) and evaluation (test) sequences ---------------------------
VALIDATION_SPLITS = ("val", "validation")


def _split_file():
    """sequence id -> split from train.split_file (checked at parse time against the planned table), or None."""
    from grip.workflow.dataset import read_split_file

    split_file = resolve_path(config["train"].get("split_file"))
    return read_split_file(split_file, PLANNED) if split_file else None


SPLIT_FILE = _split_file()


def splits():
    """sequence id -> split of table()'s sequences: the train.split_file's when given (ids it does not list have
    none), else the table's."""
    if SPLIT_FILE is not None:
        return {s: SPLIT_FILE.get(s) for s in table()}
    return {s: e.split for s, e in table().items()}


def split_sequences(*names):
    """Sequence ids whose split is one of ``names``, in table order."""
    return [s for s, split in splits().items() if split in names]


def train_sequences():
    """The training and validation sequences; ValueError when either split is empty."""
    ids = split_sequences("train", *VALIDATION_SPLITS)
    if not split_sequences("train") or not split_sequences(*VALIDATION_SPLITS):
        raise ValueError(
            f"train: dataset {DATASET!r} needs sequences in the 'train' and 'val' (or 'validation') splits"
            " (each sequence's own split, or train.split_file)"
        )
    return ids


def folder_above(name, key):
    """A params function: the path up to ``/<name>`` of the job's first ``key`` input
    (results/<dataset>/sensors from a sequence's shard folder), derived from the input.
    """

    def parent(wildcards, input):
        first = str(input[key][0] if isinstance(input[key], list) else input[key])
        return first[: first.rindex(f"/{name}/") + len(name) + 1]

    return parent


def training_sensors(wildcards):
    """An input function, so the splits are checked only when training is asked for: train + val sensors."""
    return sensors_of(train_sequences())


def sensors_of(sequences):
    return [f"results/{DATASET}/sensors/{s}" for s in sequences]


def trained(name):
    """A network trained by the `train` target on this dataset."""
    return f"results/{DATASET}/train/{name}/model.safetensors"


def evaluated_weights(name):
    """The weights `evaluate` reads: the configured ones (default: shipped), or the `train` target's."""
    return trained(name) if config["evaluate"]["weights"] == "trained" else WEIGHTS[name]


def training_config(name):
    return resolve_path(config["train"][name])


def variant_outputs():
    return [f"results/{DATASET}/train/variants/{v}/model.safetensors" for v in config["train"]["variants"]]


def training_options(wildcards):
    """grip train flags shared by every network: seed, device, no progress bar in logs, the body model, epochs,
    split file."""
    train = config["train"]
    options = [
        f"--seed {config['seed']}",
        f"--device {train['device']}",
        "--no-progress",
    ]
    options += [
        f"--model {BODY['name']} --gender {BODY['gender']}",
        BODY_OPTIONS,
    ]  # the shards' body model
    if train.get("epochs"):
        options.append(f"--epochs {train['epochs']}")
    if train.get("split_file"):
        options.append(f"--train-split {resolve_path(train['split_file'])}")
    return " ".join(o for o in options if o)


# -- the evaluate target --------------------------------------------------------------------------
def test_sequences():
    return split_sequences(config["evaluate"]["split"])


def evaluate_inputs(wildcards):
    tests = test_sequences()
    if not tests:
        raise ValueError(
            f"evaluate: no sequence of dataset {DATASET!r} is in split {config['evaluate']['split']!r}"
            " (set evaluate.split, or train.split_file)"
        )
    return {
        "sequences": [f"results/{DATASET}/input/{s}.h5" for s in tests],
        "meshes": sorted({f"results/{DATASET}/meshes/{table()[s].object_id}.ply" for s in tests}),
        "train_sensors": sensors_of(split_sequences("train")),
        "cnet": evaluated_weights("cnet"),
        "rnet": evaluated_weights("rnet"),
        "anet": evaluated_weights("anet"),
        "variants": variant_outputs(),
    }


def evaluate_options(wildcards, input):
    """Variant rows (name=model file) and the perturbation switch."""
    names = list(config["train"]["variants"])
    options = [f"--variant {name}={path}" for name, path in zip(names, input.variants)]
    if not config["evaluate"]["perturbation"]:
        options.append("--no-perturbation")
    if not config["evaluate"]["optimisation"]:
        options.append("--no-optimisation")
    if config["train"].get("split_file"):
        options.append(f"--split-file {resolve_path(config['train']['split_file'])}")
    return " ".join(options)


# -- the transfer target -------------------------------------------------------------------------


def transfer_outputs(wildcards):
    """An input function (checked only when `transfer` is asked for): the summaries of transfer.pairs;
    ValueError for a pair naming a sequence or object not in the dataset."""
    outputs = []
    entries, known_objects = table(), objects()
    for pair in config["transfer"]["pairs"]:
        if pair["sequence"] not in entries:
            why = " (synth did not write it: see its card.json)" if pair["sequence"] in PLANNED else ""
            raise ValueError(f"transfer.pairs: sequence {pair['sequence']!r} is not in dataset {DATASET!r}{why}")
        if pair["object"] not in known_objects:
            raise ValueError(f"transfer.pairs: object {pair['object']!r} is not an object of dataset {DATASET!r}")
        outputs.append(f"results/{DATASET}/transfer/{pair['sequence']}/{pair['object']}.json")
    return outputs

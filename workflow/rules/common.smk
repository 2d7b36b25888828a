# Shared workflow pieces: config validation, the sequence table, wildcard constraints, input functions.
import grip
from grip.dataset import sequence_table
from grip.dataset import weight_paths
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
GRIP_VERSION = grip.__version__
DATASET = config["dataset"]
ADAPTER = config["source"]["adapter"]
CONDA_ENV = "../../envs/grip.yaml"
SEQUENCES = sequence_table(config)
OBJECTS = sorted({entry.object_id for entry in SEQUENCES.values()})
WEIGHTS = weight_paths(config["weights"])


wildcard_constraints:
    dataset=r"[A-Za-z0-9][A-Za-z0-9_.-]*",
    object=r"[A-Za-z0-9][A-Za-z0-9_.+-]*",
    sequence=r"[A-Za-z0-9][A-Za-z0-9_.+-]*(/[A-Za-z0-9][A-Za-z0-9_.+-]*)*",


def results(stage, pattern):
    """results/<dataset>/<stage>/<pattern> for every sequence."""
    return [f"results/{DATASET}/{stage}/{s}{pattern}" for s in SEQUENCES]


def raw_sequence(wildcards):
    """The canonical file a sequence starts from: the synth output, a canonical file, or a converted one."""
    if ADAPTER == "synth":
        return f"results/{wildcards.dataset}/synth"
    if ADAPTER == "canonical":
        return SEQUENCES[wildcards.sequence].source
    return f"results/{wildcards.dataset}/raw/{wildcards.sequence}.h5"


def raw_sequence_file(wildcards):
    """Like ``raw_sequence`` but the file itself (inside the synth folder for synth)."""
    if ADAPTER == "synth":
        return SEQUENCES[wildcards.sequence].source
    return raw_sequence(wildcards)


def first_of_object(wildcards):
    """A sequence showing ``wildcards.object``: its raw file names the object's mesh."""
    return next(s for s, e in SEQUENCES.items() if e.object_id == wildcards.object)


def object_raw(wildcards):
    sequence = first_of_object(wildcards)
    return raw_sequence(SimpleNamespace(dataset=wildcards.dataset, sequence=sequence))


def object_raw_file(wildcards):
    sequence = first_of_object(wildcards)
    return raw_sequence_file(SimpleNamespace(dataset=wildcards.dataset, sequence=sequence))


def mesh_of(wildcards):
    """The cleaned mesh of a sequence's object."""
    return f"results/{wildcards.dataset}/meshes/{SEQUENCES[wildcards.sequence].object_id}.ply"


def mesh_setting(name):
    """A cleaning parameter for one object: its override in meshes.objects, else the default."""
    return lambda wildcards: config["meshes"]["objects"].get(wildcards.object, {}).get(name, config["meshes"][name])


def hands_input(wildcards):
    """What the hand networks start from: the denoised arms if ANet runs, else the prepared input."""
    stage = "arms" if config["arms"]["denoise"] else "input"
    return f"results/{wildcards.dataset}/{stage}/{wildcards.sequence}.h5"


def final_outputs():
    return [
        *results("hands", ".h5"),
        *results("physics", ".json"),
        *results("metrics", ".json"),
        *results("previews", ".mp4"),
        *results("export", ".h5"),
        f"results/{DATASET}/report/summary.html",
    ]


STAGES = [
    "clean_mesh:results/{dataset}/meshes/{object}.ply",
    "ingest:results/{dataset}/input/{sequence}.h5",
    "sensors:results/{dataset}/sensors/{sequence}",
    "predict_hands:results/{dataset}/cnet/{sequence}.h5",
    "refine_hands:results/{dataset}/hands/{sequence}.h5",
    "check_physics:results/{dataset}/physics/{sequence}.json",
    "compute_metrics:results/{dataset}/metrics/{sequence}.json",
]


def write_failures():
    """results/<dataset>/report/failures.json: the sequences without outputs, their failed stage and error."""
    import json
    import os
    from grip.dataset import collect_failures

    path = f"results/{DATASET}/report/failures.json"
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path + ".tmp", "w") as handle:
        objects = {s: e.object_id for s, e in SEQUENCES.items()}
        json.dump(collect_failures(DATASET, objects, STAGES), handle, indent=1)
    os.replace(path + ".tmp", path)
    return path

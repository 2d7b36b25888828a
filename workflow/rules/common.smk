# Shared workflow pieces: config validation, versions, wildcard constraints.
import grip
from snakemake.utils import validate


validate(config, "../schemas/config.schema.yaml")

GRIP_VERSION = grip.__version__
DATASET = config["dataset"]
CONDA_ENV = "../../envs/grip.yaml"


wildcard_constraints:
    dataset=r"[A-Za-z0-9][A-Za-z0-9_.-]*",


wildcard_constraints:
    object=r"[A-Za-z0-9][A-Za-z0-9_.-]*",
    sequence=r"[A-Za-z0-9][A-Za-z0-9_.-]*",


def demo_outputs():
    return [
        f"results/{DATASET}/demo/summary.json",
        f"results/{DATASET}/demo/demo.png",
        f"results/{DATASET}/meshes/box.json",
        f"results/{DATASET}/sensors",
        f"results/{DATASET}/previews/demo_reach_box.mp4",
        f"results/{DATASET}/previews/demo_reach_box.png",
    ]

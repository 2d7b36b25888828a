# GRIP workflow: upgrade a whole motion-capture dataset with generated hands.
# Thin top level: configuration, validation, and one rules file per stage.
from snakemake.utils import min_version

min_version("9.0")


configfile: "config/config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/demo.smk"
include: "workflow/rules/meshes.smk"
include: "workflow/rules/sensors.smk"
include: "workflow/rules/render.smk"


rule all:
    default_target: True
    input:
        demo_outputs(),

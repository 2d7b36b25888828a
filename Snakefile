# GRIP workflow: upgrade a whole motion-capture dataset with generated hands.
# Thin top level: configuration, validation, one rules file per stage.
from snakemake.utils import min_version

min_version("9.0")


configfile: "config/config.yaml"


# The report's front page (snakemake --report): what the workflow does and where each result comes from.
report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/jobs.smk"
include: "workflow/rules/synth.smk"
include: "workflow/rules/ingest.smk"
include: "workflow/rules/meshes.smk"
include: "workflow/rules/sensors.smk"
include: "workflow/rules/hands.smk"
include: "workflow/rules/retarget.smk"
include: "workflow/rules/physics.smk"
include: "workflow/rules/metrics.smk"
include: "workflow/rules/render.smk"
include: "workflow/rules/export.smk"
include: "workflow/rules/report.smk"
include: "workflow/rules/train.smk"
include: "workflow/rules/evaluate.smk"
include: "workflow/rules/transfer.smk"


rule all:
    default_target: True
    input:
        # an input function: for synth, the sequences its checkpoint really wrote
        final_outputs,


onstart:
    # notes the start and any cancel (SIGINT, SIGTERM): failures.json says "cancelled" for what a cancel stopped
    note_run_start()


onerror:
    # --keep-going finished what it could: write the report anyway, listing the sequences that failed
    # (results/<dataset>/report/failures.json). Never raises.
    report_after_failure(log)

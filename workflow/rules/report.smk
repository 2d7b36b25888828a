# The dataset report: summary table, metric distributions, per-object bars, physics pass rates, heatmaps.
# For synth, its failures also list the planned sequences synth did not write (its card's failed_sequences).
# `snakemake --report` after a run with failures packs the sequences that finished; this rule's caption names
# the others (common.smk: sequences, unfinished_sequences).


rule failures:
    input:
        # every chunk's last manifests: each sequence's outputs are written, or failure markers of a failed stage
        manifests=sequence_results,
    output:
        "results/{dataset}/report/failures.json",
    log:
        "logs/failures/{dataset}.log",
    localrule: True
    run:
        write_failures_file(output[0], log[0])


rule report:
    input:
        # the chunks' manifests (in `snakemake --report`: the finished sequences' files, common.smk: sequences)
        outputs=sequence_results,
        failures="results/{dataset}/report/failures.json",
        synth=synth_folder,
    output:
        html=report(
            "results/{dataset}/report/summary.html",
            caption="../report/summary.rst",
            category="Summary",
        ),
        md="results/{dataset}/report/summary.md",
        metrics=report(
            "results/{dataset}/report/metrics.png",
            caption="../report/metrics.rst",
            category="Summary",
        ),
        per_object=report(
            "results/{dataset}/report/per_object.png",
            caption="../report/metrics.rst",
            category="Summary",
        ),
        physics=report(
            "results/{dataset}/report/physics.png",
            caption="../report/physics.rst",
            category="Summary",
        ),
        heatmaps=report(
            "results/{dataset}/report/heatmaps.png",
            caption="../report/heatmaps.rst",
            category="Summary",
        ),
    log:
        "logs/report/{dataset}.log",
    conda:
        CONDA_ENV
    threads: 1
    resources:
        mem_mb=3000,
        runtime=10,
    params:
        grip_version=GRIP_VERSION,
        body=BODY_OPTIONS,
        results=lambda wildcards: f"results/{wildcards.dataset}",
        outdir=subpath(output.html, parent=True),
        failures=lambda wildcards, input: [
            *("--failures", input.failures),
            *(["--failures", f"{input.synth}/card.json"] if input.synth else []),
        ],
        unfinished=unfinished_sequences,  # for the caption of `snakemake --report`: the sequences it lacks
    shell:
        "grip report --results {params.results:q} --dataset {wildcards.dataset:q} --out {params.outdir:q}"
        " {params.failures:q} {params.body:q} > {log:q} 2>&1"


rule verify:
    # the run fails (after the report) while a sequence has failed: the error names them, failures.json says why
    input:
        failures="results/{dataset}/report/failures.json",
        report="results/{dataset}/report/summary.html",
    output:
        "results/{dataset}/report/upgraded.json",
    log:
        "logs/verify/{dataset}.log",
    localrule: True
    run:
        verify_upgrade(input.failures, output[0], log[0])

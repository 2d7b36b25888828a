# The embedded demo (until the full DAG lands): body model, a canonical sequence
# file, the hand fast path, proximity distances and a figure.


rule demo:
    output:
        summary="results/{dataset}/demo/summary.json",
        sequence="results/{dataset}/demo/sequence.h5",
        mesh="results/{dataset}/demo/box.ply",
        figure=report(
            "results/{dataset}/demo/demo.png",
            caption="../report/demo.rst",
            category="Demo",
        ),
    log:
        "logs/demo/{dataset}.log",
    benchmark:
        "benchmarks/demo/{dataset}.tsv"
    params:
        grip_version=GRIP_VERSION,
        outdir=subpath(output.summary, parent=True),
    threads: 1
    resources:
        mem_mb=4000,
        runtime=15,
    conda:
        CONDA_ENV
    shell:
        "grip demo --out {params.outdir} > {log} 2>&1"

# Synthetic data: the embedded demo's source, and the default weights' training set.
# A checkpoint: a planned sequence none of whose grasps pass the gates is not written (card.json names
# it under failed_sequences), so what runs after synth is re-planned from what it wrote (table()).


checkpoint synth:
    input:
        config=config["source"].get("config") or [],
    output:
        directory("results/{dataset}/synth"),
    log:
        "logs/synth/{dataset}.log",
    benchmark:
        "benchmarks/synth/{dataset}.tsv"
    conda:
        CONDA_ENV
    threads: 2
    resources:
        mem_mb=6000,
        runtime=120,
    params:
        grip_version=GRIP_VERSION,
    shell:
        "grip synth {input.config:q} --out {output:q} --workers {threads} --no-progress > {log:q} 2>&1"
